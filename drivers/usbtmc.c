/* usbtmc.c - USBTMC framing: headers, bTag sequencing, EOM, short reads,
 * and clearing the device when an exchange goes wrong. */
#include "usbtmc.h"

#include <stdio.h>
#include <string.h>

#include "drv.h"

#define MAX_MSG 4096

void usbtmc_init(usbtmc *u, const usbtmc_transport *t, void *ctx, int timeout_ms)
{
    u->t = t;
    u->ctx = ctx;
    u->tag = 0;
    u->timeout_ms = timeout_ms;
}

static uint8_t next_tag(usbtmc *u)
{
    u->tag = (uint8_t)(u->tag == 255 ? 1 : u->tag + 1);
    return u->tag;
}

size_t usbtmc_header(uint8_t *h, uint8_t msg_id, uint8_t tag, uint32_t size, uint8_t attributes)
{
    memset(h, 0, USBTMC_HEADER);
    h[0] = msg_id;
    h[1] = tag;
    h[2] = (uint8_t)~tag;
    h[4] = (uint8_t)size;
    h[5] = (uint8_t)(size >> 8);
    h[6] = (uint8_t)(size >> 16);
    h[7] = (uint8_t)(size >> 24);
    h[8] = attributes;
    size_t n = USBTMC_HEADER + (msg_id == USBTMC_DEV_DEP_MSG_OUT ? size : 0);
    return (n + 3) & ~(size_t)3;
}

/* A failed exchange leaves the device mid-transfer: clear it so the next
 * one starts clean; the original error is what the caller sees. */
static int fail_clear(usbtmc *u)
{
    char e2[DRV_ERRLEN];
    u->t->clear(u->ctx, e2, sizeof e2);
    return -1;
}

int usbtmc_write(usbtmc *u, const char *msg, char *err, size_t errlen)
{
    uint8_t buf[USBTMC_HEADER + MAX_MSG + 4];
    size_t len = strlen(msg);
    if (len > MAX_MSG) {
        snprintf(err, errlen, "usbtmc: message of %zu bytes too long", len);
        return -1;
    }
    size_t n = usbtmc_header(buf, USBTMC_DEV_DEP_MSG_OUT, next_tag(u), (uint32_t)len, 1 /* EOM */);
    memcpy(buf + USBTMC_HEADER, msg, len);
    memset(buf + USBTMC_HEADER + len, 0, n - USBTMC_HEADER - len);
    if (u->t->bulk_out(u->ctx, buf, n, u->timeout_ms, err, errlen))
        return fail_clear(u);
    return 0;
}

/* One DEV_DEP_MSG_IN transfer for tag: its payload appended to out. */
static int read_transfer(usbtmc *u, uint8_t tag, char *out, size_t cap, size_t *len, int *eom, char *err,
                         size_t errlen)
{
    uint8_t buf[USBTMC_HEADER + MAX_MSG + 4];
    size_t have = 0, want = 0;
    int header = 0;
    while (!header || have < USBTMC_HEADER + want) {
        size_t got = 0;
        if (u->t->bulk_in(u->ctx, buf + have, sizeof buf - have, &got, u->timeout_ms, err, errlen))
            return -1;
        if (got == 0) {
            snprintf(err, errlen, "usbtmc: empty bulk-in transfer");
            return -1;
        }
        have += got;
        if (!header && have >= USBTMC_HEADER) {
            uint8_t inverse = (uint8_t)(255 - tag);
            if (buf[0] != 2 || buf[1] != tag || buf[2] != inverse) {
                snprintf(err, errlen, "usbtmc: answer with MsgID %u bTag %u, expected 2 and %u", buf[0], buf[1], tag);
                return -1;
            }
            want = (size_t)buf[4] | (size_t)buf[5] << 8 | (size_t)buf[6] << 16 | (size_t)buf[7] << 24;
            if (want > MAX_MSG || *len + want >= cap) {
                snprintf(err, errlen, "usbtmc: answer of %zu bytes does not fit", want);
                return -1;
            }
            *eom = buf[8] & 1;
            header = 1;
        }
    }
    memcpy(out + *len, buf + USBTMC_HEADER, want);
    *len += want;
    return 0;
}

int usbtmc_read(usbtmc *u, char *out, size_t cap, char *err, size_t errlen)
{
    size_t len = 0;
    for (int eom = 0; !eom;) {
        uint8_t req[USBTMC_HEADER];
        uint8_t tag = next_tag(u);
        size_t want = cap - 1 - len < MAX_MSG ? cap - 1 - len : MAX_MSG;
        usbtmc_header(req, USBTMC_REQUEST_DEV_DEP_MSG_IN, tag, (uint32_t)want, 0);
        if (u->t->bulk_out(u->ctx, req, USBTMC_HEADER, u->timeout_ms, err, errlen) ||
            read_transfer(u, tag, out, cap, &len, &eom, err, errlen))
            return fail_clear(u);
    }
    while (len && (out[len - 1] == '\n' || out[len - 1] == '\r'))
        len--;
    out[len] = '\0';
    return 0;
}

int usbtmc_query(usbtmc *u, const char *cmd, char *out, size_t cap, char *err, size_t errlen)
{
    return usbtmc_write(u, cmd, err, errlen) || usbtmc_read(u, out, cap, err, errlen) ? -1 : 0;
}
