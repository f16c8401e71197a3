/* emu_usbtmc.c - the emulated USBTMC power meter (see emu_usbtmc.h).
 *
 * usbfs is asynchronous: SUBMITURB hands the kernel a URB and returns,
 * REAPURBNDELAY later returns a finished one (or EAGAIN), DISCARDURB
 * cancels one (it is then reaped with -ENOENT: how libusb's timeouts end).
 * Finished URBs wait in `done`; bulk-IN URBs without an answer yet wait in
 * `flying`. Since umockdev runs us in the client's address space, a URB is
 * read and written through umockdev's resolved copies, which it writes
 * back when the reap ioctl completes. */
#include <linux/ioctl.h>
#include <linux/usbdevice_fs.h>

#include <errno.h>
#include <pthread.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include <umockdev.h>

#include "emu_usbtmc.h"

#define EP_OUT 0x02
#define EP_IN 0x81
#define DARK_W 1e-9 /* the meter's offset until zeroed */

struct emu_usbtmc {
    UMockdevTestbed *tb;
    UMockdevIoctlBase *handler;
    pthread_mutex_t mu;
    char devnode[64], serial[32];
    /* the meter */
    double power, ripple, wavelength, range, zero;
    int averaging, auto_range, reads; /* reads: MEAS:POW? answered */
    /* what was seen */
    char last[256];
    int commands, clears, driver_bound, detached;
    emu_fault fault;
    /* USBTMC state: the message being received, the answer to send */
    char msg[1024];
    size_t msg_len;
    char reply[256];
    size_t reply_len, sent; /* the answer, and how much of it went out */
    int in_requested;
    uint8_t in_tag;
    GList *done, *flying; /* UMockdevIoctlData of URBs */
};

/* ---- the meter's SCPI ---- */

static void answer(emu_usbtmc *e, const char *fmt, double v)
{
    snprintf(e->reply, sizeof e->reply, fmt, v);
    e->reply_len = strlen(e->reply);
}

static void scpi_one(emu_usbtmc *e, const char *c)
{
    while (*c == ':' || *c == ' ')
        c++;
    const char *arg = strchr(c, ' ');
    double v = arg ? atof(arg + 1) : 0;
    size_t head = arg ? (size_t)(arg - c) : strlen(c);
    e->commands++;
    snprintf(e->last, sizeof e->last, "%s", c);
    if (!strncasecmp(c, "*IDN?", head)) {
        snprintf(e->reply, sizeof e->reply, "Emu Instruments,PM-EMU,%s,1.0\n", e->serial);
        e->reply_len = strlen(e->reply);
    } else if (!strncasecmp(c, "SENS:CORR:WAV", head))
        e->wavelength = v;
    else if (!strncasecmp(c, "SENS:AVER:COUN", head))
        e->averaging = (int)v;
    else if (!strncasecmp(c, "POW:DC:RANG:AUTO", head))
        e->auto_range = arg && !strcasecmp(arg + 1, "ON");
    else if (!strncasecmp(c, "SENS:POW:RANG", head))
        e->range = v;
    else if (!strncasecmp(c, "SENS:CORR:COLL:ZERO", head))
        e->zero = DARK_W;
    else if (!strncasecmp(c, "MEAS:POW?", head)) {
        if (!e->auto_range && e->power > e->range)
            answer(e, "9.9E37\n", 0);
        else /* +r, -r, 0 in turn: a known spread around the power */
            answer(e, "%.9E\n", e->power + e->ripple * ((e->reads % 3 == 0) - (e->reads % 3 == 1)) + DARK_W - e->zero);
        e->reads++;
    }
}

/* A whole message: commands separated by ';'. */
static void scpi(emu_usbtmc *e, char *m)
{
    for (char *save, *c = strtok_r(m, ";", &save); c; c = strtok_r(NULL, ";", &save))
        scpi_one(e, c);
}

/* ---- USBTMC over the bulk endpoints ---- */

static void bulk_out(emu_usbtmc *e, const uint8_t *b, size_t n)
{
    if (n < 12 || b[1] + b[2] != 255)
        return; /* a real device would stall; the driver's timeout covers it */
    uint32_t size = (uint32_t)b[4] | (uint32_t)b[5] << 8 | (uint32_t)b[6] << 16 | (uint32_t)b[7] << 24;
    if (b[0] == 1) { /* DEV_DEP_MSG_OUT */
        if (size > n - 12 || e->msg_len + size >= sizeof e->msg)
            return;
        memcpy(e->msg + e->msg_len, b + 12, size);
        e->msg_len += size;
        if (b[8] & 1) { /* EOM */
            e->msg[e->msg_len] = '\0';
            e->msg_len = 0;
            scpi(e, e->msg);
        }
    } else if (b[0] == 2) { /* REQUEST_DEV_DEP_MSG_IN */
        e->in_requested = 1;
        e->in_tag = b[1];
    }
}

/* Fill one IN URB with (a piece of) the answer. */
static void fill_in(emu_usbtmc *e, struct usbdevfs_urb *urb, size_t *sent)
{
    uint8_t *buf = urb->buffer;
    size_t n = 0, piece = e->fault == EMU_SHORT ? 3 : e->reply_len;
    if (*sent == 0) {
        uint8_t tag = e->fault == EMU_WRONG_TAG ? (uint8_t)(e->in_tag + 1) : e->in_tag;
        uint32_t len = (uint32_t)e->reply_len;
        uint8_t h[12] = {2, tag, (uint8_t)~tag, 0, len & 255, len >> 8 & 255, 0, 0, 1 /* EOM */, 0, 0, 0};
        memcpy(buf, h, 12);
        n = 12;
    }
    if (piece > e->reply_len - *sent)
        piece = e->reply_len - *sent;
    memcpy(buf + n, e->reply + *sent, piece);
    n += piece;
    *sent += piece;
    if (*sent == e->reply_len)
        while (n % 4 && n < (size_t)urb->buffer_length)
            buf[n++] = 0; /* alignment bytes */
    urb->actual_length = (int)n;
    urb->status = 0;
}

/* Hand waiting IN URBs the answer, if there is one and it was asked for. */
static void serve(emu_usbtmc *e)
{
    while (e->flying && e->in_requested && e->reply_len) {
        if (e->fault == EMU_SILENT) { /* this answer is lost */
            e->reply_len = 0;
            e->in_requested = 0;
            e->fault = EMU_OK;
            return;
        }
        UMockdevIoctlData *u = e->flying->data;
        e->flying = g_list_delete_link(e->flying, e->flying);
        fill_in(e, (struct usbdevfs_urb *)u->data, &e->sent);
        e->done = g_list_append(e->done, u);
        if (e->sent == e->reply_len) {
            e->sent = 0;
            e->reply_len = 0;
            e->in_requested = 0;
            if (e->fault == EMU_WRONG_TAG || e->fault == EMU_SHORT)
                e->fault = EMU_OK;
        }
    }
}

static void reset_transfer_state(emu_usbtmc *e)
{
    e->msg_len = 0;
    e->reply_len = 0;
    e->sent = 0;
    e->in_requested = 0;
}

/* ---- control transfers: string descriptors and the USBTMC clear ---- */

static size_t string_descriptor(emu_usbtmc *e, int index, uint8_t *d)
{
    const char *s = index == 1 ? "Emu Instruments" : index == 2 ? "PM-EMU" : e->serial;
    if (index == 0) {
        memcpy(d, "\x04\x03\x09\x04", 4); /* en-US */
        return 4;
    }
    size_t n = strlen(s);
    d[0] = (uint8_t)(2 + 2 * n);
    d[1] = 3;
    for (size_t i = 0; i < n; i++) {
        d[2 + 2 * i] = (uint8_t)s[i];
        d[3 + 2 * i] = 0;
    }
    return 2 + 2 * n;
}

static void control(emu_usbtmc *e, struct usbdevfs_urb *urb)
{
    uint8_t *b = urb->buffer, reply[128];
    size_t n = 0;
    int type = b[0], req = b[1], value = b[2] | b[3] << 8, want = b[6] | b[7] << 8;
    urb->status = 0;
    if (type == 0x80 && req == 6 && value >> 8 == 3)
        n = string_descriptor(e, value & 255, reply);
    else if (type == 0xA1 && req == 5) { /* INITIATE_CLEAR */
        e->clears++;
        reset_transfer_state(e);
        reply[0] = 1; /* STATUS_SUCCESS */
        n = 1;
    } else if (type == 0xA1 && req == 6) { /* CHECK_CLEAR_STATUS */
        reply[0] = 1;
        reply[1] = 0;
        n = 2;
    } else
        urb->status = -EPIPE; /* stall */
    if ((int)n > want)
        n = (size_t)want;
    memcpy(b + 8, reply, n);
    urb->actual_length = (int)n;
}

/* ---- the usbfs ioctls ---- */

static void submit(emu_usbtmc *e, UMockdevIoctlClient *client, UMockdevIoctlData *arg)
{
    UMockdevIoctlData *u = umockdev_ioctl_data_resolve(arg, 0, sizeof(struct usbdevfs_urb), NULL);
    struct usbdevfs_urb *urb = (struct usbdevfs_urb *)u->data;
    UMockdevIoctlData *b =
        umockdev_ioctl_data_resolve(u, offsetof(struct usbdevfs_urb, buffer), (gsize)urb->buffer_length, NULL);
    g_object_unref(b); /* u keeps it */
    if (urb->type == USBDEVFS_URB_TYPE_CONTROL && urb->buffer_length >= 8) {
        control(e, urb);
        e->done = g_list_append(e->done, u);
    } else if (urb->type == USBDEVFS_URB_TYPE_BULK && urb->endpoint == EP_OUT) {
        bulk_out(e, urb->buffer, (size_t)urb->buffer_length);
        urb->actual_length = urb->buffer_length;
        urb->status = 0;
        e->done = g_list_append(e->done, u);
    } else if (urb->type == USBDEVFS_URB_TYPE_BULK && urb->endpoint == EP_IN) {
        e->flying = g_list_append(e->flying, u);
    } else {
        g_object_unref(u);
        umockdev_ioctl_client_complete(client, -1, EINVAL);
        return;
    }
    serve(e);
    umockdev_ioctl_client_complete(client, 0, 0);
}

static void reap(emu_usbtmc *e, UMockdevIoctlClient *client, UMockdevIoctlData *arg)
{
    if (!e->done) {
        umockdev_ioctl_client_complete(client, -1, EAGAIN);
        return;
    }
    UMockdevIoctlData *u = e->done->data;
    e->done = g_list_delete_link(e->done, e->done);
    UMockdevIoctlData *p = umockdev_ioctl_data_resolve(arg, 0, sizeof(void *), NULL);
    umockdev_ioctl_data_set_ptr(p, 0, u);
    g_object_unref(p);
    g_object_unref(u);
    umockdev_ioctl_client_complete(client, 0, 0);
}

static gint same_client_urb(gconstpointer data, gconstpointer addr)
{
    return ((const UMockdevIoctlData *)data)->client_addr != (gulong)addr;
}

static void discard(emu_usbtmc *e, UMockdevIoctlClient *client, UMockdevIoctlData *arg)
{
    GList *l = g_list_find_custom(e->flying, *(void **)arg->data, same_client_urb);
    if (!l) {
        umockdev_ioctl_client_complete(client, -1, EINVAL);
        return;
    }
    UMockdevIoctlData *u = l->data;
    e->flying = g_list_delete_link(e->flying, l);
    ((struct usbdevfs_urb *)u->data)->status = -ENOENT;
    ((struct usbdevfs_urb *)u->data)->actual_length = 0;
    e->done = g_list_append(e->done, u);
    umockdev_ioctl_client_complete(client, 0, 0);
}

/* The kernel's usbtmc driver is bound until the driver disconnects it. */
static int kernel_driver(emu_usbtmc *e, unsigned long req, UMockdevIoctlData *arg)
{
    if (req == USBDEVFS_GETDRIVER) {
        UMockdevIoctlData *d = umockdev_ioctl_data_resolve(arg, 0, sizeof(struct usbdevfs_getdriver), NULL);
        int rc = e->driver_bound ? 0 : ENODATA;
        if (e->driver_bound)
            snprintf(((struct usbdevfs_getdriver *)d->data)->driver, USBDEVFS_MAXDRIVERNAME, "usbtmc");
        g_object_unref(d);
        return rc;
    }
    if (req == USBDEVFS_IOCTL) {
        UMockdevIoctlData *d = umockdev_ioctl_data_resolve(arg, 0, sizeof(struct usbdevfs_ioctl), NULL);
        int code = ((struct usbdevfs_ioctl *)d->data)->ioctl_code;
        g_object_unref(d);
        if (code == (int)USBDEVFS_DISCONNECT && e->driver_bound) {
            e->driver_bound = 0;
            e->detached = 1;
            return 0;
        }
        return code == (int)USBDEVFS_CONNECT ? 0 : ENODATA;
    }
    if (req == USBDEVFS_DISCONNECT_CLAIM) {
        if (e->driver_bound)
            e->detached = 1;
        e->driver_bound = 0;
        return 0;
    }
    return e->driver_bound ? EBUSY : 0; /* CLAIMINTERFACE */
}

static gboolean on_ioctl(UMockdevIoctlBase *h, UMockdevIoctlClient *client, gpointer data)
{
    (void)h;
    emu_usbtmc *e = data;
    unsigned long req = umockdev_ioctl_client_get_request(client);
    UMockdevIoctlData *arg = umockdev_ioctl_client_get_arg(client);
    pthread_mutex_lock(&e->mu);
    gboolean handled = TRUE;
    int unplugged = e->fault == EMU_UNPLUGGED || e->fault == EMU_BLIP;
    if (unplugged && (req == USBDEVFS_SUBMITURB || req == USBDEVFS_CLAIMINTERFACE ||
                      req == USBDEVFS_DISCONNECT_CLAIM || req == USBDEVFS_IOCTL)) {
        if (e->fault == EMU_BLIP)
            e->fault = EMU_OK;
        umockdev_ioctl_client_complete(client, -1, ENODEV);
    } else if (req == USBDEVFS_SUBMITURB)
        submit(e, client, arg);
    else if (req == USBDEVFS_REAPURB || req == USBDEVFS_REAPURBNDELAY)
        reap(e, client, arg);
    else if (req == USBDEVFS_DISCARDURB)
        discard(e, client, arg);
    else if (req == USBDEVFS_GET_CAPABILITIES) {
        UMockdevIoctlData *d = umockdev_ioctl_data_resolve(arg, 0, sizeof(uint32_t), NULL);
        *(uint32_t *)d->data = USBDEVFS_CAP_BULK_CONTINUATION | USBDEVFS_CAP_NO_PACKET_SIZE_LIM |
                               USBDEVFS_CAP_REAP_AFTER_DISCONNECT | USBDEVFS_CAP_ZERO_PACKET;
        g_object_unref(d);
        umockdev_ioctl_client_complete(client, 0, 0);
    } else if (req == USBDEVFS_GETDRIVER || req == USBDEVFS_IOCTL || req == USBDEVFS_DISCONNECT_CLAIM ||
               req == USBDEVFS_CLAIMINTERFACE) {
        int rc = kernel_driver(e, req, arg);
        umockdev_ioctl_client_complete(client, rc ? -1 : 0, rc);
    } else if (req == USBDEVFS_RELEASEINTERFACE || req == USBDEVFS_CLEAR_HALT || req == USBDEVFS_RESETEP ||
               req == USBDEVFS_RESET || req == USBDEVFS_SETINTERFACE || req == USBDEVFS_SETCONFIGURATION)
        umockdev_ioctl_client_complete(client, 0, 0);
    else
        handled = FALSE;
    pthread_mutex_unlock(&e->mu);
    return handled;
}

/* ---- the testbed ---- */

/* Device descriptor, then configuration 1: one TMC interface (class fe,
 * subclass 03, protocol 01) with bulk-OUT 0x02, bulk-IN 0x81, interrupt-IN
 * 0x83. */
static void descriptors_hex(unsigned vendor, unsigned product, char *out, size_t cap)
{
    snprintf(out, cap,
             "1201000200000040%02x%02x%02x%02x0001010203010902270001010080320904000003fe030100"
             "0705020240000007058102400000070583030800ff",
             vendor & 255, vendor >> 8, product & 255, product >> 8);
}

emu_usbtmc *emu_usbtmc_new(unsigned vendor, unsigned product, const char *serial, int addr)
{
    emu_usbtmc *e = calloc(1, sizeof *e);
    if (!e)
        return NULL;
    pthread_mutex_init(&e->mu, NULL);
    snprintf(e->serial, sizeof e->serial, "%s", serial);
    snprintf(e->devnode, sizeof e->devnode, "/dev/bus/usb/001/%03d", addr);
    e->auto_range = 1;
    e->averaging = 1;
    e->driver_bound = 1;
    e->tb = umockdev_testbed_new();
    e->handler = umockdev_ioctl_base_new();
    g_signal_connect(e->handler, "handle-ioctl", G_CALLBACK(on_ioctl), e);
    if (!umockdev_testbed_attach_ioctl(e->tb, e->devnode, e->handler, NULL)) {
        emu_usbtmc_free(e);
        return NULL;
    }
    char desc[256], rec[1024];
    descriptors_hex(vendor, product, desc, sizeof desc);
    snprintf(rec, sizeof rec,
             "P: /devices/pci0000:00/usb1/1-%d\nN: bus/usb/001/%03d\nE: SUBSYSTEM=usb\nE: DEVTYPE=usb_device\n"
             "E: DRIVER=usb\nE: BUSNUM=001\nE: DEVNUM=%03d\nE: DEVNAME=%s\n"
             "A: busnum=1\\n\nA: devnum=%d\\n\nA: speed=480\\n\nA: bConfigurationValue=1\\n\n"
             "A: serial=%s\\n\nH: descriptors=%s\n",
             addr, addr, addr, e->devnode, addr, serial, desc);
    if (!umockdev_testbed_add_from_string(e->tb, rec, NULL)) {
        emu_usbtmc_free(e);
        return NULL;
    }
    return e;
}

void emu_usbtmc_free(emu_usbtmc *e)
{
    if (!e)
        return;
    if (e->tb) {
        umockdev_testbed_detach_ioctl(e->tb, e->devnode, NULL);
        g_object_unref(e->tb);
    }
    if (e->handler)
        g_object_unref(e->handler);
    g_list_free_full(e->done, g_object_unref);
    g_list_free_full(e->flying, g_object_unref);
    pthread_mutex_destroy(&e->mu);
    free(e);
}

#define LOCKED(e, stmt)                                                                                                \
    do {                                                                                                               \
        pthread_mutex_lock(&(e)->mu);                                                                                  \
        stmt;                                                                                                          \
        pthread_mutex_unlock(&(e)->mu);                                                                                \
    } while (0)

void emu_usbtmc_set_power(emu_usbtmc *e, double watts, double ripple)
{
    LOCKED(e, e->power = watts; e->ripple = ripple; e->reads = 0);
}
void emu_usbtmc_set_fault(emu_usbtmc *e, emu_fault f) { LOCKED(e, e->fault = f); }
void emu_usbtmc_last_command(emu_usbtmc *e, char *out, int cap) { LOCKED(e, snprintf(out, (size_t)cap, "%s", e->last)); }

static int locked_int(emu_usbtmc *e, const int *field)
{
    pthread_mutex_lock(&e->mu);
    int v = *field;
    pthread_mutex_unlock(&e->mu);
    return v;
}

int emu_usbtmc_commands(emu_usbtmc *e) { return locked_int(e, &e->commands); }
int emu_usbtmc_clears(emu_usbtmc *e) { return locked_int(e, &e->clears); }
int emu_usbtmc_detached(emu_usbtmc *e) { return locked_int(e, &e->detached); }
int emu_usbtmc_averaging(emu_usbtmc *e) { return locked_int(e, &e->averaging); }
int emu_usbtmc_auto_range(emu_usbtmc *e) { return locked_int(e, &e->auto_range); }

double emu_usbtmc_wavelength(emu_usbtmc *e)
{
    pthread_mutex_lock(&e->mu);
    double v = e->wavelength;
    pthread_mutex_unlock(&e->mu);
    return v;
}
