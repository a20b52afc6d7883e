/*
 * A tiny scanner/LDV controller written against Debian's libmodbus, laid out
 * like sldv's default register map (sldv_core/modbus/default_map.toml), for
 * interoperability tests of the Python client with an implementation nobody
 * here wrote.
 *
 * usage: sldv_libmodbus_server big|little
 *   listens on 127.0.0.1, an ephemeral port, printed as "port N" on stdout.
 *
 * Behaviour: the mirror feedback (input 0..3) follows the command (holding
 * 0..3) at once, the settled/laser/signal bits are on; every read of the input
 * registers is a fresh measurement: the sequence counter (input 8..9, starting
 * at 65534 so that it carries into the high word) goes up by one.
 *
 * Floats are split into words by hand: libmodbus 3.1.6's modbus_set_float_*
 * helpers get the byte order wrong on some variants.
 */
#include <errno.h>
#include <modbus.h>
#include <netinet/in.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

static int little_words = 0;

static void put32(uint16_t *regs, int addr, uint32_t v) {
    uint16_t hi = (uint16_t)(v >> 16), lo = (uint16_t)(v & 0xFFFF);
    if (little_words) { regs[addr] = lo; regs[addr + 1] = hi; }
    else { regs[addr] = hi; regs[addr + 1] = lo; }
}

static void putf(uint16_t *regs, int addr, float f) {
    uint32_t v;
    memcpy(&v, &f, sizeof v);
    put32(regs, addr, v);
}

int main(int argc, char **argv) {
    if (argc != 2 || (strcmp(argv[1], "big") && strcmp(argv[1], "little"))) {
        fprintf(stderr, "usage: %s big|little\n", argv[0]);
        return 2;
    }
    little_words = strcmp(argv[1], "little") == 0;
    modbus_t *ctx = modbus_new_tcp("127.0.0.1", 0);
    /* bits, input bits, holding registers, input registers */
    modbus_mapping_t *mb = modbus_mapping_new(0, 4, 4, 15);
    if (!ctx || !mb) { fprintf(stderr, "libmodbus: %s\n", modbus_strerror(errno)); return 1; }
    int server = modbus_tcp_listen(ctx, 1);
    if (server < 0) { fprintf(stderr, "listen: %s\n", modbus_strerror(errno)); return 1; }
    struct sockaddr_in sa; socklen_t len = sizeof sa;
    getsockname(server, (struct sockaddr *)&sa, &len);
    printf("port %d\n", ntohs(sa.sin_port));
    fflush(stdout);

    uint32_t counter = 65534;
    mb->tab_input_bits[0] = 1; mb->tab_input_bits[1] = 1; mb->tab_input_bits[2] = 1; mb->tab_input_bits[3] = 0;
    putf(mb->tab_input_registers, 4, 100.0f);    /* ldv_range, mm/s/V */
    putf(mb->tab_input_registers, 6, 45.5f);     /* reference_frequency, Hz */
    putf(mb->tab_input_registers, 10, 12.5f);    /* velocity_amplitude, mm/s */
    putf(mb->tab_input_registers, 12, -30.25f);  /* velocity_phase, deg */
    mb->tab_input_registers[14] = 873;           /* signal_level, 0.1 % */
    put32(mb->tab_input_registers, 8, counter);

    uint8_t query[MODBUS_TCP_MAX_ADU_LENGTH];
    int hdr = modbus_get_header_length(ctx);
    for (;;) {
        int s = modbus_tcp_accept(ctx, &server);
        if (s < 0) break;
        for (;;) {
            int rc = modbus_receive(ctx, query);
            if (rc == 0) continue;          /* not for us */
            if (rc < 0) break;              /* connection closed */
            if (query[hdr] == 0x04) {        /* read input registers: a fresh measurement */
                counter++;
                put32(mb->tab_input_registers, 8, counter);
            }
            /* the feedback mirrors the command words as written (same word order) */
            memcpy(mb->tab_input_registers, mb->tab_registers, 4 * sizeof(uint16_t));
            if (modbus_reply(ctx, query, rc, mb) < 0) break;
        }
        close(s);
    }
    modbus_mapping_free(mb);
    modbus_free(ctx);
    return 0;
}
