/* host_glue.c: what the host programs share: one-line user errors, option numbers, the hand push. */
#define _POSIX_C_SOURCE 200809L
#include "host_glue.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>


static const char *prog_name = "aeroctl";

void host_set_prog(const char *name) { prog_name = name; }

_Noreturn void host_die(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "%s: error: ", prog_name);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    exit(2);
}

double host_num(const char *flag, const char *text)
{
    char *end;
    errno = 0;
    double v = strtod(text, &end);
    if (errno || end == text || *end || !isfinite(v)) host_die("%s: not a finite number: '%s'", flag, text);
    return v;
}

int host_fields(const char *flag, const char *text, double *v, int n)
{
    char buf[256];
    if (strlen(text) >= sizeof buf) host_die("%s: too long", flag);
    strcpy(buf, text);
    int k = 0;
    char *save = NULL;
    for (char *tok = strtok_r(buf, ":", &save); tok; tok = strtok_r(NULL, ":", &save)) {
        if (k == n) host_die("%s: too many fields in '%s'", flag, text);
        v[k++] = host_num(flag, tok);
    }
    return k;
}

void host_pair(const char *flag, const char *text, const char *what, double *a, double *b)
{
    char buf[128];
    const char *comma = strchr(text, ',');
    if (strlen(text) >= sizeof buf || !comma) host_die("%s: want %s, got '%s'", flag, what, text);
    memcpy(buf, text, (size_t)(comma - text));
    buf[comma - text] = 0;
    *a = host_num(flag, buf);
    *b = host_num(flag, comma + 1);
}

_Static_assert(GAINS_RECORD_BYTES <= BOARD_HOST_GAIN_SLOT_BYTES, "a gains record fits one host gain slot");

void host_push_parse(const char *flag, const char *text, host_push_t *push)
{
    char buf[256];
    if (strlen(text) >= sizeof buf) host_die("%s: too long", flag);
    strcpy(buf, text);
    push->h_m = push->alpha_rad = 0.0;
    push->at_s = push->for_s = -1.0;
    push->ramp_s = 0.3;
    char *save = NULL;
    for (char *tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        char *eq = strchr(tok, '=');
        if (!eq) host_die("%s: want KEY=VALUE (h, alpha, alpha_deg, at, for, ramp), got '%s'", flag, tok);
        *eq = 0;
        double v = host_num(flag, eq + 1);
        if (!strcmp(tok, "h"))
            push->h_m = v;
        else if (!strcmp(tok, "alpha"))
            push->alpha_rad = v;
        else if (!strcmp(tok, "alpha_deg"))
            push->alpha_rad = v * 3.14159265358979323846 / 180.0;
        else if (!strcmp(tok, "at"))
            push->at_s = v;
        else if (!strcmp(tok, "for"))
            push->for_s = v;
        else if (!strcmp(tok, "ramp"))
            push->ramp_s = v;
        else
            host_die("%s: unknown key '%s' (h, alpha, alpha_deg, at, for, ramp)", flag, tok);
    }
    if (push->at_s < 0.0 || push->for_s < 0.0) host_die("%s: at=S and for=S are required (S >= 0)", flag);
    if (!(push->ramp_s >= 0.0 && push->ramp_s <= 60.0)) host_die("%s: ramp must be in [0, 60] s", flag);
    if (fabs(push->h_m) > 0.04 || fabs(push->alpha_rad) > 0.4)
        host_die("%s: |h| <= 0.04 m and |alpha| <= 0.4 rad", flag);
}
