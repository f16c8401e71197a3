/* detector_usbtmc.c - a USB optical power meter as a USBTMC device over
 * libusb, speaking SCPI (*IDN?, SENS:CORR:WAV, SENS:AVER:COUN,
 * POW:DC:RANG:AUTO, SENS:POW:RANG, SENS:CORR:COLL:ZERO, MEAS:POW?).
 *
 * The device is found by vendor id and a TMC interface (class 0xfe,
 * subclass 3), optionally by serial number; a kernel driver bound to the
 * interface is detached. When the device is unplugged, the next call
 * reopens it once before giving up. A reading is the mean of a few
 * MEAS:POW? answers, its std their spread over sqrt(n); SCPI's 9.9e37
 * marks over-range. */
#include <libusb.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "detector.h"
#include "usbtmc.h"

#define TMC_CLASS 0xFE
#define TMC_SUBCLASS 0x03
#define REQ_INITIATE_CLEAR 5
#define REQ_CHECK_CLEAR_STATUS 6

typedef struct {
    libusb_context *usb;
    libusb_device_handle *h;
    int iface;
    uint8_t ep_out, ep_in;
    long vendor;
    char serial[64];
    int timeout_ms, n_reads;
    int last_rc; /* libusb's code of the last failed transfer: tells an unplug */
    usbtmc tmc;
    drv_reporter rep;
} pm_dev;

static int t_out(void *ctx, const uint8_t *buf, size_t len, int timeout_ms, char *err, size_t errlen)
{
    pm_dev *d = ctx;
    int done = 0, rc = libusb_bulk_transfer(d->h, d->ep_out, (unsigned char *)buf, (int)len, &done, timeout_ms);
    if (rc || (size_t)done != len) {
        d->last_rc = rc;
        snprintf(err, errlen, "usb bulk out: %s", rc ? libusb_strerror(rc) : "short write");
        return -1;
    }
    return 0;
}

static int t_in(void *ctx, uint8_t *buf, size_t cap, size_t *got, int timeout_ms, char *err, size_t errlen)
{
    pm_dev *d = ctx;
    int done = 0, rc = libusb_bulk_transfer(d->h, d->ep_in, buf, (int)cap, &done, timeout_ms);
    if (rc) {
        d->last_rc = rc;
        snprintf(err, errlen, "usb bulk in: %s", libusb_strerror(rc));
        return -1;
    }
    *got = (size_t)done;
    return 0;
}

static int t_clear(void *ctx, char *err, size_t errlen)
{
    pm_dev *d = ctx;
    uint8_t st[2];
    int rc = libusb_control_transfer(d->h, 0xA1, REQ_INITIATE_CLEAR, 0, (uint16_t)d->iface, st, 1, d->timeout_ms);
    for (int k = 0; rc >= 0 && k < 50; k++) {
        rc = libusb_control_transfer(d->h, 0xA1, REQ_CHECK_CLEAR_STATUS, 0, (uint16_t)d->iface, st, 2, d->timeout_ms);
        if (rc < 0 || st[0] != 2 /* STATUS_PENDING */)
            break;
    }
    libusb_clear_halt(d->h, d->ep_out);
    libusb_clear_halt(d->h, d->ep_in);
    if (rc < 0) {
        snprintf(err, errlen, "usbtmc clear: %s", libusb_strerror(rc));
        return -1;
    }
    return 0;
}

static const usbtmc_transport usb_transport = {t_out, t_in, t_clear};

/* The TMC interface of dev and its bulk endpoints, or -1. */
static int tmc_interface(libusb_device *dev, int *iface, uint8_t *out, uint8_t *in)
{
    struct libusb_config_descriptor *cfg;
    if (libusb_get_active_config_descriptor(dev, &cfg))
        return -1;
    int found = -1;
    for (int i = 0; i < cfg->bNumInterfaces && found < 0; i++) {
        const struct libusb_interface_descriptor *a = &cfg->interface[i].altsetting[0];
        if (a->bInterfaceClass != TMC_CLASS || a->bInterfaceSubClass != TMC_SUBCLASS)
            continue;
        *out = *in = 0;
        for (int e = 0; e < a->bNumEndpoints; e++) {
            const struct libusb_endpoint_descriptor *ep = &a->endpoint[e];
            if ((ep->bmAttributes & 3) != LIBUSB_TRANSFER_TYPE_BULK)
                continue;
            if (ep->bEndpointAddress & LIBUSB_ENDPOINT_IN)
                *in = ep->bEndpointAddress;
            else
                *out = ep->bEndpointAddress;
        }
        if (*in && *out) {
            *iface = a->bInterfaceNumber;
            found = 0;
        }
    }
    libusb_free_config_descriptor(cfg);
    return found;
}

static int serial_matches(libusb_device_handle *h, libusb_device *dev, const char *want)
{
    if (!want[0])
        return 1;
    struct libusb_device_descriptor dd;
    unsigned char s[128];
    if (libusb_get_device_descriptor(dev, &dd) || !dd.iSerialNumber ||
        libusb_get_string_descriptor_ascii(h, dd.iSerialNumber, s, sizeof s) < 0)
        return 0;
    return !strcmp((const char *)s, want);
}

static int find_and_claim(pm_dev *d, char *err, size_t errlen)
{
    libusb_device **list;
    ssize_t n = libusb_get_device_list(d->usb, &list);
    if (n < 0) {
        snprintf(err, errlen, "usb: %s", libusb_strerror((int)n));
        return -1;
    }
    int rc = -1, why_rc = 0;
    const char *why = NULL; /* a matching device that could not be used: what failed */
    for (ssize_t i = 0; i < n && rc; i++) {
        struct libusb_device_descriptor dd;
        if (libusb_get_device_descriptor(list[i], &dd) || dd.idVendor != d->vendor ||
            tmc_interface(list[i], &d->iface, &d->ep_out, &d->ep_in))
            continue;
        if ((why_rc = libusb_open(list[i], &d->h))) {
            why = "it cannot be opened";
            continue;
        }
        if (!serial_matches(d->h, list[i], d->serial)) {
            libusb_close(d->h);
            d->h = NULL;
            continue;
        }
        libusb_set_auto_detach_kernel_driver(d->h, 1); /* a bound usbtmc kernel driver */
        if ((why_rc = libusb_claim_interface(d->h, d->iface))) {
            libusb_close(d->h);
            d->h = NULL;
            why = "its interface cannot be claimed";
            continue;
        }
        rc = 0;
    }
    libusb_free_device_list(list, 1);
    if (rc && why) /* not "no device": permissions or another program holding it */
        snprintf(err, errlen, "no USBTMC device with vendor 0x%04lx%s%s: one of that vendor was found, but %s: %s",
                 d->vendor, d->serial[0] ? " and serial " : "", d->serial, why, libusb_strerror(why_rc));
    else if (rc)
        snprintf(err, errlen, "no USBTMC device with vendor 0x%04lx%s%s", d->vendor, d->serial[0] ? " and serial " : "",
                 d->serial);
    else
        usbtmc_init(&d->tmc, &usb_transport, d, d->timeout_ms);
    return rc;
}

static void release(pm_dev *d)
{
    if (d->h) {
        libusb_release_interface(d->h, d->iface);
        libusb_close(d->h);
        d->h = NULL;
    }
}

/* A SCPI exchange; an unplugged device is reopened once. */
static int scpi(pm_dev *d, const char *cmd, char *out, size_t cap, char *err, size_t errlen)
{
    for (int attempt = 0; attempt < 2; attempt++) {
        if (!d->h && find_and_claim(d, err, errlen))
            return -1;
        d->last_rc = 0;
        int rc = out ? usbtmc_query(&d->tmc, cmd, out, cap, err, errlen) : usbtmc_write(&d->tmc, cmd, err, errlen);
        if (rc == 0)
            return 0;
        if (d->last_rc != LIBUSB_ERROR_NO_DEVICE && d->last_rc != LIBUSB_ERROR_IO)
            return -1;
        if (attempt == 0)
            drv_report(&d->rep, DRV_NOTE_RETRY, "usb %s: %s; reopening the device", cmd, err);
        release(d); /* unplugged: find it again */
    }
    return -1;
}

static int pm_identify(void *hw, char *idn, size_t len, char *err, size_t errlen)
{
    return scpi(hw, "*IDN?", idn, len, err, errlen);
}

static int pm_wavelength(void *hw, double nm, char *err, size_t errlen)
{
    char c[64];
    snprintf(c, sizeof c, "SENS:CORR:WAV %.3f", nm);
    return scpi(hw, c, NULL, 0, err, errlen);
}

static int pm_averaging(void *hw, int count, char *err, size_t errlen)
{
    char c[64];
    snprintf(c, sizeof c, "SENS:AVER:COUN %d", count);
    return scpi(hw, c, NULL, 0, err, errlen);
}

static int pm_range(void *hw, double w, char *err, size_t errlen)
{
    char c[64];
    if (w > 0)
        snprintf(c, sizeof c, "POW:DC:RANG:AUTO OFF;:SENS:POW:RANG %.6g", w);
    else
        snprintf(c, sizeof c, "POW:DC:RANG:AUTO ON");
    return scpi(hw, c, NULL, 0, err, errlen);
}

static int pm_zero(void *hw, char *err, size_t errlen)
{
    return scpi(hw, "SENS:CORR:COLL:ZERO", NULL, 0, err, errlen);
}

static int pm_read(void *hw, drv_reading *r, char *err, size_t errlen)
{
    pm_dev *d = hw;
    double sum = 0, sum2 = 0;
    r->over_range = 0;
    for (int k = 0; k < d->n_reads; k++) {
        char out[128], *end;
        if (scpi(d, "MEAS:POW?", out, sizeof out, err, errlen))
            return -1;
        double v = strtod(out, &end);
        if (end == out) {
            snprintf(err, errlen, "power meter answered '%.40s' to MEAS:POW?", out);
            return -1;
        }
        if (fabs(v) >= 9e37) /* SCPI's overflow marker */
            r->over_range = 1;
        sum += v;
        sum2 += v * v;
    }
    double n = d->n_reads, mean = sum / n;
    r->value = mean; /* over range: the marker itself, with the flag */
    r->std = n > 1 && !r->over_range ? sqrt(fmax(0.0, (sum2 - n * mean * mean) / (n - 1)) / n) : 0.0;
    return 0;
}

static void pm_close(void *hw)
{
    pm_dev *d = hw;
    release(d);
    libusb_exit(d->usb);
    free(d);
}

static const drv_detector_hw pm_ops = {pm_identify, pm_wavelength, pm_averaging, pm_range,
                                       pm_zero,     pm_read,       pm_close};

int drv_detector_usbtmc_open(const drv_kv *kv, drv_detector *det, char *err, size_t errlen)
{
    pm_dev *d = calloc(1, sizeof *d);
    double timeout;
    long reads;
    if (!d) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    if (drv_kv_int(kv, "vendor", 0x1313, 1, 0xFFFF, &d->vendor, err, errlen) ||
        drv_kv_double(kv, "timeout_s", 2.0, 0.01, 60, &timeout, err, errlen) ||
        drv_kv_int(kv, "reads", 3, 1, 1000, &reads, err, errlen)) {
        free(d);
        return -1;
    }
    const char *serial = drv_kv_str(kv, "serial", "");
    if (strlen(serial) >= sizeof d->serial) { /* cut, it would match no device */
        drv_kv_error(kv, "serial", err, errlen, "is longer than 63 characters");
        free(d);
        return -1;
    }
    snprintf(d->serial, sizeof d->serial, "%s", serial);
    d->timeout_ms = (int)(timeout * 1000);
    d->n_reads = (int)reads;
    d->rep = drv_kv_reporter(kv);
    if (kv->check_only) {
        free(d);
        return 0;
    }
    int rc = libusb_init(&d->usb);
    if (rc) {
        snprintf(err, errlen, "usb: %s", libusb_strerror(rc));
        free(d);
        return -1;
    }
    if (find_and_claim(d, err, errlen)) {
        libusb_exit(d->usb);
        free(d);
        return -1;
    }
    det->ops = &pm_ops;
    det->hw = d;
    return 0;
}
