/* fuzz_csv.c - the points CSV that gonio fit reads (cli/measure_csv.c):
 * any bytes are read or refused with a message; what is read is finite,
 * not negative, and leaves grouped and sorted with no point twice. */
#define _GNU_SOURCE
#include <math.h>
#include <stdio.h>
#include <sys/mman.h>
#include <unistd.h>

#include "fuzz.h"
#include "measure_csv.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    /* the reader takes a path: the input lives in a memory file */
    int fd = memfd_create("fuzz.csv", 0);
    if (fd < 0)
        return 0;
    if (write(fd, data, size) != (ssize_t)size) {
        close(fd);
        return 0;
    }
    char path[64], err[256] = "";
    snprintf(path, sizeof path, "/proc/self/fd/%d", fd);
    fit_obs *obs = NULL;
    size_t n = 0;
    if (measure_csv_read(path, "T,R", &obs, &n, err, sizeof err) == 0) {
        for (size_t i = 0; i < n; i++) {
            if (!isfinite(obs[i].value) || obs[i].value < 0 || !isfinite(obs[i].p.theta_s))
                abort();
            /* grouped and sorted (incidence, T before R, angle), none twice */
            const sim_point *a = i ? &obs[i - 1].p : NULL, *b = &obs[i].p;
            if (a && !(a->theta_i < b->theta_i ||
                       (a->theta_i == b->theta_i &&
                        (a->side < b->side || (a->side == b->side && a->theta_s < b->theta_s)))))
                abort();
        }
        free(obs);
    } else if (!err[0]) {
        abort();
    }
    close(fd);
    return 0;
}
