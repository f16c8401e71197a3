/* jobs.h - one function over an array of jobs on as many threads, for
 * the engines' parallel parts (the plan's modes and points, the
 * multiple-scattering tables). Internal to sim/. */
#ifndef SIM_JOBS_H
#define SIM_JOBS_H

#include <stddef.h>

#define SIM_JOBS_MAX 16 /* threads at once at most */

/* fn on each of the n jobs of `size` bytes at jobs, the first on the
 * caller's thread and the others on threads of their own (up to
 * SIM_JOBS_MAX at once); a job whose thread cannot start, or beyond that
 * many, runs on the caller's after the first. Returns when every job is
 * done. Never fails. */
void sim_jobs_run(void *(*fn)(void *), void *jobs, size_t size, int n);

#endif
