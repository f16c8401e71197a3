/* emu_gpio.h - an emulated GPIO chip for the real libgpiod (v1) driver: a
 * umockdev testbed with /dev/gpiochip0 and its sysfs entry, and ioctl
 * handlers for the v1 character-device uAPI (chip and line info, line
 * handles, line events, get and set values). A line handle or event
 * request is answered with a descriptor of a second emulated node per line;
 * edges reach the event node's pty as struct gpioevent_data, so the
 * driver's poll and read are the kernel's own.
 *
 * Must run under umockdev-wrapper. The handlers run in umockdev's thread;
 * the calls below lock. */
#ifndef EMU_GPIO_H
#define EMU_GPIO_H

typedef struct emu_gpio emu_gpio;

/* A chip of n lines (n <= 16) named names[i] ("" for unnamed). */
emu_gpio *emu_gpio_new(int n, const char *const *names);
void emu_gpio_free(emu_gpio *e);

/* Drive an input line to a physical level (0/1); an edge on a line
 * requested for events is reported to its reader. */
void emu_gpio_drive(emu_gpio *e, int offset, int level);

/* The physical level of a line (what an output drives). */
int emu_gpio_level(emu_gpio *e, int offset);

/* 1 while the line is requested, as output when *is_output. */
int emu_gpio_requested(emu_gpio *e, int offset, int *is_output);

/* Another consumer holds the line: requests get EBUSY. */
void emu_gpio_hold(emu_gpio *e, int offset);

/* The chip vanishes: every line ioctl fails with ENODEV. */
void emu_gpio_unplug(emu_gpio *e);

#endif
