/* detector.h - the photodetector: identify, wavelength, averaging, range
 * (auto or fixed), zero (dark), one reading with its standard deviation and
 * an over-range flag, close. Backends (USBTMC power meter, mock) supply
 * drv_detector_hw; the checks every backend shares live here. */
#ifndef DRV_DETECTOR_H
#define DRV_DETECTOR_H

#include "drv.h"

typedef struct {
    double value;   /* W */
    double std;     /* W, of the averaged reading */
    int over_range; /* above the range (or saturated in auto range) */
} drv_reading;

typedef struct {
    int (*identify)(void *hw, char *idn, size_t idnlen, char *err, size_t errlen);
    int (*set_wavelength)(void *hw, double nm, char *err, size_t errlen);
    int (*set_averaging)(void *hw, int count, char *err, size_t errlen);
    int (*set_range)(void *hw, double watts, char *err, size_t errlen); /* <= 0: auto */
    int (*zero)(void *hw, char *err, size_t errlen);
    int (*read)(void *hw, drv_reading *r, char *err, size_t errlen);
    void (*close)(void *hw);
} drv_detector_hw;

typedef struct {
    const drv_detector_hw *ops;
    void *hw;
} drv_detector;

/* Each call below returns 0, or -1 with a message. A backend's failure is
 * its own message: for the USBTMC meter a transfer error or timeout ("usb
 * bulk in: ..."), an answer that is malformed or does not fit
 * ("usbtmc: ..."), or a device unplugged and not found again on the one
 * reopen ("no USBTMC device ..."); for the mock its injected faults. */

/* The instrument's identification string into idn. Fails with the
 * backend's error (for the USBTMC meter an answer longer than idnlen - 1
 * is one). */
int drv_detector_identify(drv_detector *d, char *idn, size_t idnlen, char *err, size_t errlen);

/* Wavelength in nm, within [200, 2500]. Fails outside it (nothing is sent)
 * or with the backend's error. */
int drv_detector_wavelength(drv_detector *d, double nm, char *err, size_t errlen);

/* Averaging count within [1, 100000]. Fails outside it (nothing is sent)
 * or with the backend's error. */
int drv_detector_averaging(drv_detector *d, int count, char *err, size_t errlen);

/* A fixed range in W (> 0), or 0 for auto range. Fails on a negative or
 * non-finite power (nothing is sent) or with the backend's error. */
int drv_detector_range(drv_detector *d, double watts, char *err, size_t errlen);

/* Zero the dark offset. Fails with the backend's error. */
int drv_detector_zero(drv_detector *d, char *err, size_t errlen);

/* One reading; a non-finite value from a backend is an error. Fails with
 * the backend's error, or "detector returned an invalid reading" (a value
 * or std not finite, a negative std); over range is no failure (the
 * flag). */
int drv_detector_read(drv_detector *d, drv_reading *r, char *err, size_t errlen);

/* Closes the backend and empties d (safe twice). Never fails. */
void drv_detector_close(drv_detector *d);

/* Open the USBTMC power meter described by kv: vendor (0x1313), serial
 * (any), timeout_s (2), reads per reading (3). 0 or -1 with a message: a
 * bad setting (naming the key), libusb failing to start, no device of the
 * vendor (and serial) with a TMC interface, or one found that cannot be
 * opened or claimed (the message says which and why: permissions, another
 * driver), out of memory. */
int drv_detector_usbtmc_open(const drv_kv *kv, drv_detector *d, char *err, size_t errlen);

#endif
