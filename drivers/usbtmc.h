/* usbtmc.h - USBTMC message framing (USB Test and Measurement Class, 1.0)
 * over a transport of bulk transfers, so the framing is tested without a
 * device and the libusb driver only moves bytes.
 *
 * Bulk-OUT: a 12-byte header (MsgID, bTag, its inverse, TransferSize
 * little-endian, EOM or TermChar attributes) then the message padded to 4
 * bytes; a read sends REQUEST_DEV_DEP_MSG_IN and collects DEV_DEP_MSG_IN
 * transfers (possibly in short pieces) until EOM, checking MsgID and bTag.
 * bTag runs 1..255, never 0. A timeout or a bad answer clears the device. */
#ifndef DRV_USBTMC_H
#define DRV_USBTMC_H

#include <stddef.h>
#include <stdint.h>

#define USBTMC_HEADER 12
#define USBTMC_DEV_DEP_MSG_OUT 1
#define USBTMC_REQUEST_DEV_DEP_MSG_IN 2

typedef struct {
    /* 0 when all len bytes went out within timeout_ms, else -1 (err) */
    int (*bulk_out)(void *ctx, const uint8_t *buf, size_t len, int timeout_ms, char *err, size_t errlen);
    /* one bulk-IN transfer of at most cap bytes: *got may be short */
    int (*bulk_in)(void *ctx, uint8_t *buf, size_t cap, size_t *got, int timeout_ms, char *err, size_t errlen);
    /* INITIATE_CLEAR and its status, then clear the halts */
    int (*clear)(void *ctx, char *err, size_t errlen);
} usbtmc_transport;

typedef struct {
    const usbtmc_transport *t;
    void *ctx;
    uint8_t tag;    /* the last bTag used */
    int timeout_ms;
} usbtmc;

void usbtmc_init(usbtmc *u, const usbtmc_transport *t, void *ctx, int timeout_ms);

/* Fill a bulk-OUT header; returns the padded length of header + payload. */
size_t usbtmc_header(uint8_t *h, uint8_t msg_id, uint8_t tag, uint32_t size, uint8_t attributes);

/* Send msg (one message, EOM set). 0 or -1. */
int usbtmc_write(usbtmc *u, const char *msg, char *err, size_t errlen);

/* Read one whole message into out (NUL-terminated, at most cap - 1 bytes,
 * trailing newline removed). 0 or -1. */
int usbtmc_read(usbtmc *u, char *out, size_t cap, char *err, size_t errlen);

/* write then read. */
int usbtmc_query(usbtmc *u, const char *cmd, char *out, size_t cap, char *err, size_t errlen);

#endif
