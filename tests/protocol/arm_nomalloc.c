/* Cortex-M4 link probe: pulls the whole frame codec (rx with its sliced checks, dispatch, every LCM decoder and
 * encoder, gain digest) into an ELF so tests can prove no allocator is linked. Built twice:
 * plain, and with PROBE_COPY, which also calls a generated _copy() (uses malloc) as the
 * negative control showing the check can fail. */
#include <stddef.h>
#include <stdint.h>

#include "proto_frame.h"
#include "proto_gain.h"

void _init(void) {}
void _fini(void) {}

int proto_arm_probe(proto_rx_state_t *st, const proto_params_t *p, const uint8_t *in, size_t n, uint8_t *out,
                    size_t cap);

int proto_arm_probe(proto_rx_state_t *st, const proto_params_t *p, const uint8_t *in, size_t n, uint8_t *out,
                    size_t cap)
{
    proto_msg_t msg;
    size_t used = 0;
    int total = 0;
    while (n > 0 && proto_rx_step(st, p, in, n, &used, &msg) == 1) {
        in += used;
        n -= used;
        if (msg.channel == PROTO_CH_GAIN_ENTRY) total += proto_gain_entry_check_digest(&msg.u.gain_entry);
        total += proto_dispatch(p, &st->replay, &st->counters, in, n, &msg); /* the whole-frame check */
        for (int ch = 0; ch < PROTO_CH_COUNT; ++ch) {                        /* every encoder reachable */
            msg.channel = (proto_channel_t)ch;
            total += proto_encode_frame(p, &msg, 1, out, cap);
        }
#ifdef PROBE_COPY
        aeroctl_msgs_telemetry_t *c = aeroctl_msgs_telemetry_t_copy(&msg.u.telemetry);
        aeroctl_msgs_telemetry_t_destroy(c);
#endif
    }
    return total;
}

/* Entry point for the linker (gc root); never run. */
void proto_arm_entry(void);
void proto_arm_entry(void)
{
    static proto_rx_state_t st;
    static proto_params_t p;
    static uint8_t in[64], out[PROTO_WIRE_MAX];
    proto_rx_init(&st);
    (void)proto_arm_probe(&st, &p, in, sizeof in, out, sizeof out);
    for (;;) {}
}
