"""Run inside pvbatch: sldv_core in ParaView's own Python (Debian's python3, numpy 1.24, scipy 1.10)."""

import json
import sys

import numpy
import scipy
from paraview import servermanager  # noqa: F401  (proves this is ParaView's interpreter)

import sldv_core

data_dir = sys.argv[1]
t = sldv_core.read_targets(f"{data_dir}/zeng1996_table2_simulated.csv")
res = sldv_core.estimate_pose(sldv_core.Scanner.from_preset("zeng-1996"), t.points, t.inputs, names=t.names)
out = res.to_dict()
out["versions"] = {"numpy": numpy.__version__, "scipy": scipy.__version__, "python": sys.version.split()[0]}
print("SLDV-JSON " + json.dumps(out))
