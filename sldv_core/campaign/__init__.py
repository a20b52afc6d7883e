"""The campaign file: placements, measurements, stacks and stored fusions in one SQLite file.

The modules inside are private; these are the public names (``sldv_core.campaign.X``,
also re-exported by :mod:`sldv_core`).
"""

from ._beams import BeamMiss, beam_checker, beam_lines, beam_misses
from ._campaign import FORMAT_VERSION, Campaign
from ._fusion import FusionBlocks, fuse_campaign, fuse_campaign_blocks, fusion_inputs
from ._fusion_store import FusionWriter, StoredFusion
from ._importing import BEAM_SCANNER_NAME, ImportSummary, beam_scanner, coherence_summary, readings_source
from ._readings_csv import VELOCITY_UNITS, ImportedReadings, read_readings_csv
from ._readings_uff import read_beams_csv, read_readings_uff
from ._records import Measurement, Placement
from ._results import (
    NO_LDV_NOISE,
    ODS_CSV_HEADER,
    campaign_result,
    iter_ods_csv,
    load_fusion,
    ods_at_campaign_points,
    ods_csv,
    stale_fusion,
    uff_note,
)
from ._stack import StackBlock

__all__ = [
    "Placement",
    "Measurement",
    "StackBlock",
    "FusionWriter",
    "StoredFusion",
    "Campaign",
    "FORMAT_VERSION",
    "fuse_campaign",
    "fuse_campaign_blocks",
    "FusionBlocks",
    "load_fusion",
    "fusion_inputs",
    "ods_at_campaign_points",
    "ods_csv",
    "iter_ods_csv",
    "stale_fusion",
    "campaign_result",
    "NO_LDV_NOISE",
    "ODS_CSV_HEADER",
    "ImportedReadings",
    "read_readings_csv",
    "VELOCITY_UNITS",
    "ImportSummary",
    "beam_scanner",
    "BEAM_SCANNER_NAME",
    "read_readings_uff",
    "read_beams_csv",
    "readings_source",
    "coherence_summary",
    "BeamMiss",
    "beam_misses",
    "beam_checker",
    "beam_lines",
    "uff_note",
]
