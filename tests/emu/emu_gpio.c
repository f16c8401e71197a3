/* emu_gpio.c - the emulated GPIO chip (see emu_gpio.h).
 *
 * Nodes: /dev/gpiochip0 (the chip), /dev/gpioemu-h<N> (the handle of line
 * N) and /dev/gpioemu-e<N> (its event request). The chip's handler opens
 * the line's node itself and hands the descriptor back in the request, as
 * the kernel hands back an anonymous file; umockdev runs the handler in the
 * client's process, so the number is valid there. */
#include <linux/gpio.h>

#include <errno.h>
#include <fcntl.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <umockdev.h>

#include "emu_gpio.h"

#define MAX_LINES 16

typedef struct {
    char name[GPIO_MAX_NAME_SIZE], consumer[GPIO_MAX_NAME_SIZE];
    int level;       /* physical */
    int requested;   /* 0 free, 1 handle, 2 events */
    int output, active_low;
    unsigned eventflags;
    int event_pty;   /* master side of the event node */
} emu_line;

struct emu_gpio {
    UMockdevTestbed *tb;
    UMockdevIoctlBase *handler;
    pthread_mutex_t mu;
    int n, unplugged;
    emu_line line[MAX_LINES];
};

static int node_line(const char *devnode, char kind)
{
    char want[] = "/dev/gpioemu-?";
    want[sizeof want - 2] = kind;
    if (strncmp(devnode, want, sizeof want - 1))
        return -1;
    return atoi(devnode + sizeof want - 1);
}

static void line_info(emu_gpio *e, UMockdevIoctlData *arg, int *rc)
{
    UMockdevIoctlData *d = umockdev_ioctl_data_resolve(arg, 0, sizeof(struct gpioline_info), NULL);
    struct gpioline_info *li = (struct gpioline_info *)d->data;
    if (li->line_offset >= (unsigned)e->n)
        *rc = EINVAL;
    else {
        emu_line *l = &e->line[li->line_offset];
        li->flags = (l->requested ? GPIOLINE_FLAG_KERNEL : 0) | (l->output ? GPIOLINE_FLAG_IS_OUT : 0) |
                    (l->active_low ? GPIOLINE_FLAG_ACTIVE_LOW : 0);
        memcpy(li->name, l->name, sizeof li->name);
        memcpy(li->consumer, l->consumer, sizeof li->consumer);
    }
    g_object_unref(d);
}

/* The descriptor of a line's node, opened here for the client. */
static int open_node(char kind, unsigned off)
{
    char path[64];
    snprintf(path, sizeof path, "/dev/gpioemu-%c%u", kind, off);
    return open(path, O_RDWR | O_CLOEXEC);
}

static int claim(emu_line *l, const char *consumer, int kind)
{
    if (l->requested)
        return EBUSY;
    l->requested = kind;
    snprintf(l->consumer, sizeof l->consumer, "%s", consumer);
    return 0;
}

static void line_handle(emu_gpio *e, UMockdevIoctlData *arg, int *rc)
{
    UMockdevIoctlData *d = umockdev_ioctl_data_resolve(arg, 0, sizeof(struct gpiohandle_request), NULL);
    struct gpiohandle_request *r = (struct gpiohandle_request *)d->data;
    unsigned off = r->lineoffsets[0];
    if (r->lines != 1 || off >= (unsigned)e->n) /* the driver asks for one line at a time */
        *rc = EINVAL;
    else if (!(*rc = claim(&e->line[off], r->consumer_label, 1))) {
        emu_line *l = &e->line[off];
        l->output = !!(r->flags & GPIOHANDLE_REQUEST_OUTPUT);
        l->active_low = !!(r->flags & GPIOHANDLE_REQUEST_ACTIVE_LOW);
        if (l->output)
            l->level = !!r->default_values[0] ^ l->active_low;
        r->fd = open_node('h', off);
        if (r->fd < 0)
            *rc = errno;
    }
    g_object_unref(d);
}

static void line_event(emu_gpio *e, UMockdevIoctlData *arg, int *rc)
{
    UMockdevIoctlData *d = umockdev_ioctl_data_resolve(arg, 0, sizeof(struct gpioevent_request), NULL);
    struct gpioevent_request *r = (struct gpioevent_request *)d->data;
    unsigned off = r->lineoffset;
    if (off >= (unsigned)e->n)
        *rc = EINVAL;
    else if (!(*rc = claim(&e->line[off], r->consumer_label, 2))) {
        emu_line *l = &e->line[off];
        l->output = 0;
        l->active_low = !!(r->handleflags & GPIOHANDLE_REQUEST_ACTIVE_LOW);
        l->eventflags = r->eventflags;
        r->fd = open_node('e', off);
        if (r->fd < 0)
            *rc = errno;
    }
    g_object_unref(d);
}

/* GET or SET_LINE_VALUES on a line's own node. */
static void line_values(emu_gpio *e, int off, unsigned long req, UMockdevIoctlData *arg, int *rc)
{
    UMockdevIoctlData *d = umockdev_ioctl_data_resolve(arg, 0, sizeof(struct gpiohandle_data), NULL);
    struct gpiohandle_data *v = (struct gpiohandle_data *)d->data;
    emu_line *l = &e->line[off];
    if (req == GPIOHANDLE_GET_LINE_VALUES_IOCTL)
        v->values[0] = (uint8_t)(l->level ^ l->active_low);
    else if (l->output)
        l->level = !!v->values[0] ^ l->active_low;
    else
        *rc = EPERM;
    g_object_unref(d);
}

static gboolean on_ioctl(UMockdevIoctlBase *h, UMockdevIoctlClient *client, gpointer data)
{
    (void)h;
    emu_gpio *e = data;
    unsigned long req = umockdev_ioctl_client_get_request(client);
    UMockdevIoctlData *arg = umockdev_ioctl_client_get_arg(client);
    const char *node = umockdev_ioctl_client_get_devnode(client);
    int rc = 0, off = node_line(node, 'h');
    if (off < 0)
        off = node_line(node, 'e');
    pthread_mutex_lock(&e->mu);
    if (e->unplugged)
        rc = ENODEV;
    else if (off >= 0 && off < e->n &&
             (req == GPIOHANDLE_GET_LINE_VALUES_IOCTL || req == GPIOHANDLE_SET_LINE_VALUES_IOCTL))
        line_values(e, off, req, arg, &rc);
    else if (req == GPIO_GET_CHIPINFO_IOCTL) {
        UMockdevIoctlData *d = umockdev_ioctl_data_resolve(arg, 0, sizeof(struct gpiochip_info), NULL);
        struct gpiochip_info *ci = (struct gpiochip_info *)d->data;
        snprintf(ci->name, sizeof ci->name, "gpiochip0");
        snprintf(ci->label, sizeof ci->label, "goniolab-emu");
        ci->lines = (uint32_t)e->n;
        g_object_unref(d);
    } else if (req == GPIO_GET_LINEINFO_IOCTL)
        line_info(e, arg, &rc);
    else if (req == GPIO_GET_LINEHANDLE_IOCTL)
        line_handle(e, arg, &rc);
    else if (req == GPIO_GET_LINEEVENT_IOCTL)
        line_event(e, arg, &rc);
    else
        rc = ENOTTY;
    pthread_mutex_unlock(&e->mu);
    umockdev_ioctl_client_complete(client, rc ? -1 : 0, rc);
    return TRUE;
}

static int add_node(emu_gpio *e, const char *name, const char *subsystem, int minor)
{
    char rec[512], dev[64];
    snprintf(dev, sizeof dev, "/dev/%s", name);
    if (!umockdev_testbed_attach_ioctl(e->tb, dev, e->handler, NULL))
        return -1;
    snprintf(rec, sizeof rec,
             "P: /devices/platform/gpio-emu/%s\nN: %s\nE: SUBSYSTEM=%s\nE: DEVNAME=%s\nE: MAJOR=254\n"
             "E: MINOR=%d\nA: dev=254:%d\\n\n",
             name, name, subsystem, dev, minor, minor);
    return umockdev_testbed_add_from_string(e->tb, rec, NULL) ? 0 : -1;
}

/* Events are binary records: the pty must not translate a byte. */
static int raw_pty(emu_gpio *e, int off)
{
    char dev[64];
    snprintf(dev, sizeof dev, "/dev/gpioemu-e%d", off);
    int fd = umockdev_testbed_get_dev_fd(e->tb, dev);
    struct termios t;
    if (fd < 0 || tcgetattr(fd, &t))
        return -1;
    cfmakeraw(&t);
    if (tcsetattr(fd, TCSANOW, &t))
        return -1;
    e->line[off].event_pty = fd;
    return 0;
}

emu_gpio *emu_gpio_new(int n, const char *const *names)
{
    if (n < 1 || n > MAX_LINES)
        return NULL;
    emu_gpio *e = calloc(1, sizeof *e);
    if (!e)
        return NULL;
    pthread_mutex_init(&e->mu, NULL);
    e->n = n;
    e->tb = umockdev_testbed_new();
    e->handler = umockdev_ioctl_base_new();
    g_signal_connect(e->handler, "handle-ioctl", G_CALLBACK(on_ioctl), e);
    int bad = add_node(e, "gpiochip0", "gpio", 0);
    for (int i = 0; i < n && !bad; i++) {
        char h[32], ev[32];
        snprintf(e->line[i].name, sizeof e->line[i].name, "%s", names[i]);
        snprintf(h, sizeof h, "gpioemu-h%d", i);
        snprintf(ev, sizeof ev, "gpioemu-e%d", i);
        bad = add_node(e, h, "gpioemu", 100 + i) || add_node(e, ev, "gpioemu", 200 + i) || raw_pty(e, i);
    }
    if (bad) {
        emu_gpio_free(e);
        return NULL;
    }
    return e;
}

void emu_gpio_free(emu_gpio *e)
{
    if (!e)
        return;
    if (e->tb)
        g_object_unref(e->tb);
    if (e->handler)
        g_object_unref(e->handler);
    pthread_mutex_destroy(&e->mu);
    free(e);
}

void emu_gpio_drive(emu_gpio *e, int off, int level)
{
    pthread_mutex_lock(&e->mu);
    emu_line *l = &e->line[off];
    int was = l->level ^ l->active_low;
    l->level = !!level;
    int now = l->level ^ l->active_low;
    unsigned want = now ? GPIOEVENT_REQUEST_RISING_EDGE : GPIOEVENT_REQUEST_FALLING_EDGE;
    if (l->requested == 2 && now != was && (l->eventflags & want)) {
        struct timespec ts;
        clock_gettime(CLOCK_MONOTONIC, &ts);
        struct gpioevent_data ev = {(uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec,
                                    now ? GPIOEVENT_EVENT_RISING_EDGE : GPIOEVENT_EVENT_FALLING_EDGE};
        if (write(l->event_pty, &ev, sizeof ev) != (ssize_t)sizeof ev)
            fprintf(stderr, "emu_gpio: event write failed\n");
    }
    pthread_mutex_unlock(&e->mu);
}

int emu_gpio_level(emu_gpio *e, int off)
{
    pthread_mutex_lock(&e->mu);
    int v = e->line[off].level;
    pthread_mutex_unlock(&e->mu);
    return v;
}

int emu_gpio_requested(emu_gpio *e, int off, int *is_output)
{
    pthread_mutex_lock(&e->mu);
    int r = e->line[off].requested != 0;
    *is_output = e->line[off].output;
    pthread_mutex_unlock(&e->mu);
    return r;
}

void emu_gpio_hold(emu_gpio *e, int off)
{
    pthread_mutex_lock(&e->mu);
    claim(&e->line[off], "another", 1);
    pthread_mutex_unlock(&e->mu);
}

void emu_gpio_unplug(emu_gpio *e)
{
    pthread_mutex_lock(&e->mu);
    e->unplugged = 1;
    pthread_mutex_unlock(&e->mu);
}
