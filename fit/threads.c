/* threads.c - how many threads the fit's Jacobian may use when the caller
 * leaves it to the machine: the CPUs this process may run on, which a
 * container, taskset or systemd's CPUAffinity can make fewer than the
 * machine has. Asked afresh on every fit (fit/ keeps no globals). */
#define _GNU_SOURCE
#include <limits.h>
#include <sched.h>
#include <unistd.h>

#include "fit.h"

int fit_machine_threads(void)
{
    cpu_set_t set;
    CPU_ZERO(&set);
    /* fails (EINVAL) only on machines with more CPUs than a cpu_set_t holds */
    if (sched_getaffinity(0, sizeof set, &set) == 0 && CPU_COUNT(&set) > 0)
        return CPU_COUNT(&set);
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n < 1 ? 1 : n > INT_MAX ? INT_MAX : (int)n;
}
