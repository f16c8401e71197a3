/* emu_usbtmc.h - an emulated USBTMC power meter for the real libusb driver:
 * a umockdev testbed with a sysfs USB device (device and configuration
 * descriptors with a TMC interface) and an ioctl handler that answers
 * usbfs as the kernel would (SUBMITURB, REAPURB, DISCARDURB, control
 * transfers, claim, kernel-driver disconnect). Bulk-OUT messages are parsed
 * as USBTMC, their SCPI is executed, and DEV_DEP_MSG_IN answers go back on
 * bulk-IN. Faults: a wrong bTag, an answer split into short transfers, no
 * answer (a timeout), and an unplugged device.
 *
 * Must run under umockdev-wrapper (the preload library). The handler runs
 * in umockdev's own thread; the setters below lock. */
#ifndef EMU_USBTMC_H
#define EMU_USBTMC_H

typedef struct emu_usbtmc emu_usbtmc;

typedef enum {
    EMU_OK,         /* answers as a healthy meter */
    EMU_WRONG_TAG,  /* the next answer carries another bTag */
    EMU_SHORT,      /* the next answer comes as several short transfers */
    EMU_SILENT,     /* the next answer never comes */
    EMU_UNPLUGGED,  /* every transfer fails with ENODEV until EMU_OK */
    EMU_BLIP        /* the next transfer fails with ENODEV, then healthy */
} emu_fault;

/* A testbed with one meter (vendor:product, serial) on bus 1, address
 * `addr`, with a kernel driver bound to its TMC interface. NULL on error. */
emu_usbtmc *emu_usbtmc_new(unsigned vendor, unsigned product, const char *serial, int addr);
void emu_usbtmc_free(emu_usbtmc *e);

/* The power MEAS:POW? answers (W): watts + ripple, watts - ripple, watts
 * in turn, plus a 1 nW dark offset until SENS:CORR:COLL:ZERO. Over a fixed
 * range (POW:DC:RANG:AUTO OFF) the answer is SCPI's 9.9E37. */
void emu_usbtmc_set_power(emu_usbtmc *e, double watts, double ripple);
void emu_usbtmc_set_fault(emu_usbtmc *e, emu_fault f);

/* What the device saw: the last SCPI command, commands executed, clears,
 * whether its kernel driver was detached. */
void emu_usbtmc_last_command(emu_usbtmc *e, char *out, int cap);
int emu_usbtmc_commands(emu_usbtmc *e);
int emu_usbtmc_clears(emu_usbtmc *e);
int emu_usbtmc_detached(emu_usbtmc *e);
double emu_usbtmc_wavelength(emu_usbtmc *e);
int emu_usbtmc_averaging(emu_usbtmc *e);
int emu_usbtmc_auto_range(emu_usbtmc *e);

#endif
