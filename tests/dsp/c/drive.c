/* drive.c -- runs an exported DSP (mesg export --format c) open loop over the whole
 * range of its inputs, for tests/dsp/test_codegen.py: built with the generated
 * mesg_dsp.c and mesg_host.c under -fsanitize=address,undefined, it must exit 0 with
 * nothing on stderr.
 *
 * Usage: drive STEPS. The steps are split into phases: a ramp over the whole input
 * range, full scale held (both signs, saturating), alternating full scale, random over
 * the whole range (every input, with the excitation), small random values, the raw
 * extreme codes (fixed point: the most negative code too, which the host adapter never
 * produces), and volts far outside the ADC range through the host adapter. Every sample
 * checks the invariants of the interface: the DAC outputs within their clamp (and the
 * saturation bits saying when they were clamped), every output within its format. */

#include "mesg_dsp.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

void mesg_host_step(void *state, const double *in, double *out);
void mesg_host_reset(void *state);
size_t mesg_host_state_size(void);

static uint64_t rng_state = 0x9e3779b97f4a7c15u;

static uint64_t next_random(void)
{
    /* xorshift64*: deterministic, portable */
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return rng_state * UINT64_C(2685821657736338717);
}

/* Uniform in [-1, 1]. */
static double uniform(void)
{
    return (double)(next_random() >> 11) / 4503599627370496.0 - 1.0;
}

#if MESG_FIXED_POINT
/* Fixed point: the inputs are codes. */
#define FIXED 1
#define CODE_MAX ((double)(sizeof(mesg_sample) == 2 ? 32767 : 2147483647))
#define CODE_MIN ((double)(sizeof(mesg_sample) == 2 ? -32768 : -2147483647 - 1))
#define FULL_SCALE CODE_MAX
#define DAC_X_LIMIT floor(MESG_DAC_LIMIT_V / MESG_LSB_DAC_X_V + 1e-9)
#define DAC_Y_LIMIT floor(MESG_DAC_LIMIT_V / MESG_LSB_DAC_Y_V + 1e-9)
#define ADC_RANGE_V (MESG_LSB_INPUT_V * (CODE_MAX + 1.0))
#else
#define FIXED 0
#define FULL_SCALE 10.0
#define CODE_MAX 10.0
#define CODE_MIN (-10.0)
#define DAC_X_LIMIT MESG_DAC_LIMIT_V
#define DAC_Y_LIMIT MESG_DAC_LIMIT_V
#define ADC_RANGE_V 10.0
#endif

static mesg_sample sample(double value)
{
    if (value > CODE_MAX) value = CODE_MAX;
    if (value < CODE_MIN) value = CODE_MIN;
#if FIXED
    return (mesg_sample)floor(value + 0.5 > CODE_MAX ? CODE_MAX : value + 0.5);
#else
    return (mesg_sample)value;
#endif
}

static long failures = 0;
static long clamped = 0;

static void fail(long step, const char *what, double value)
{
    if (failures < 10) printf("step %ld: %s (%.17g)\n", step, what, value);
    ++failures;
}

static void check(long step, const mesg_output *o)
{
    double dac_x = (double)o->dac_x, dac_y = (double)o->dac_y;
    if (!(fabs(dac_x) <= DAC_X_LIMIT)) fail(step, "dac_x outside its clamp", dac_x);
    if (!(fabs(dac_y) <= DAC_Y_LIMIT)) fail(step, "dac_y outside its clamp", dac_y);
    if (o->saturated != 0) ++clamped;
    if ((o->saturated & ~3u) != 0) fail(step, "unknown saturation bits", (double)o->saturated);
    if ((o->saturated & 1u) && fabs(dac_x) != DAC_X_LIMIT)
        fail(step, "dac_x flagged saturated but not at its clamp", dac_x);
    if ((o->saturated & 2u) && fabs(dac_y) != DAC_Y_LIMIT)
        fail(step, "dac_y flagged saturated but not at its clamp", dac_y);
#if FIXED
    /* saturation never gives the most negative code */
    if (!(fabs((double)o->drive_x) <= CODE_MAX)) fail(step, "drive_x code", (double)o->drive_x);
    if (!(fabs((double)o->drive_y) <= CODE_MAX)) fail(step, "drive_y code", (double)o->drive_y);
    if (!(fabs((double)o->rate_out_x) <= CODE_MAX)) fail(step, "rate_out_x", (double)o->rate_out_x);
    if (!(fabs((double)o->rate_out_y) <= CODE_MAX)) fail(step, "rate_out_y", (double)o->rate_out_y);
#else
    if (!isfinite((double)o->drive_x) || !isfinite((double)o->drive_y) ||
        !isfinite((double)o->rate_out_x) || !isfinite((double)o->rate_out_y))
        fail(step, "an output is not finite", 0.0);
#endif
}

int main(int argc, char **argv)
{
    long steps = argc > 1 ? atol(argv[1]) : 100000;
    long phase_len = steps / 10 > 0 ? steps / 10 : 1;
    long k;
    mesg_state state;
    mesg_output o;
    size_t words = (mesg_host_state_size() + sizeof(double) - 1) / sizeof(double);
    double *host_state = calloc(words, sizeof(double));
    double in[4], out[16];
    long host_steps = 0;

    if (host_state == NULL) return 3;
    if (mesg_host_state_size() != sizeof(mesg_state)) {
        printf("mesg_host_state_size %lu != sizeof(mesg_state) %lu\n",
               (unsigned long)mesg_host_state_size(), (unsigned long)sizeof(mesg_state));
        return 1;
    }
    mesg_reset(&state);
    mesg_host_reset(host_state);
    for (k = 0; k < steps; ++k) {
        long phase = (k / phase_len) % 10, j = k % phase_len;
        double r = (double)j / (double)(phase_len > 1 ? phase_len - 1 : 1);
        double a = 0.0, b = 0.0, ex = 0.0, ey = 0.0;
        if (j == 0 && phase % 3 == 0) mesg_reset(&state);
        switch (phase) {
        case 0:  /* ramp over the whole range, x up and y down */
            a = CODE_MIN + r * (CODE_MAX - CODE_MIN);
            b = CODE_MAX - r * (CODE_MAX - CODE_MIN);
            break;
        case 1:  /* full scale held: positive half the phase, then negative */
            a = b = (2 * j < phase_len) ? FULL_SCALE : -FULL_SCALE;
            break;
        case 2:  /* alternating full scale, the two channels in opposition */
            a = (k & 1) ? CODE_MAX : CODE_MIN;
            b = -a;
            ex = (k & 2) ? CODE_MAX : CODE_MIN;
            ey = -ex;
            break;
        case 3:  /* random over the whole range, every input */
            a = CODE_MAX * uniform();
            b = CODE_MAX * uniform();
            ex = CODE_MAX * uniform();
            ey = CODE_MAX * uniform();
            break;
        case 4:  /* small random values (the loop's working range) */
            a = 1e-3 * CODE_MAX * uniform();
            b = 1e-3 * CODE_MAX * uniform();
            ex = 1e-4 * CODE_MAX * uniform();
            break;
        case 5:  /* the extreme codes, at random */
            a = (next_random() & 1) ? CODE_MAX : CODE_MIN;
            b = (next_random() & 1) ? CODE_MAX : CODE_MIN;
            ex = (next_random() & 1) ? CODE_MAX : CODE_MIN;
            ey = (next_random() & 1) ? CODE_MAX : CODE_MIN;
            break;
        case 6:  /* mesg_step (no excitation): random full range */
            a = CODE_MAX * uniform();
            b = CODE_MAX * uniform();
            mesg_step(&state, sample(a), sample(b), &o);
            check(k, &o);
            continue;
        case 7:  /* a slow sine at full scale */
            a = CODE_MAX * sin(0.01 * (double)j);
            b = CODE_MAX * cos(0.0137 * (double)j);
            break;
        default:  /* 8, 9: the host adapter, volts up to far outside the ADC range */
            in[0] = ADC_RANGE_V * uniform() * ((next_random() & 7) == 0 ? 1e6 : 1.5);
            in[1] = ADC_RANGE_V * uniform() * ((next_random() & 7) == 0 ? 1e6 : 1.5);
            in[2] = ADC_RANGE_V * uniform() * ((next_random() & 15) == 0 ? 1e3 : 0.01);
            in[3] = (phase == 9) ? -in[2] : 0.0;
            mesg_host_step(host_state, in, out);
            if (!(fabs(out[0]) <= MESG_DAC_LIMIT_V) || !(fabs(out[1]) <= MESG_DAC_LIMIT_V))
                fail(k, "host DAC output outside the limit", out[0]);
            ++host_steps;
            continue;
        }
        mesg_step_inputs(&state, sample(a), sample(b), sample(ex), sample(ey), &o);
        check(k, &o);
    }
    free(host_state);
    printf("%ld steps (%ld through the host adapter), %ld with a DAC clamp, %ld failures\n",
           steps, host_steps, clamped, failures);
    return failures == 0 ? 0 : 1;
}
