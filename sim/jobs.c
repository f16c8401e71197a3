/* jobs.c - one function over an array of jobs on as many threads (see
 * jobs.h). */
#include <pthread.h>

#include "jobs.h"

void sim_jobs_run(void *(*fn)(void *), void *jobs, size_t size, int n)
{
    char *at = jobs;
    pthread_t tid[SIM_JOBS_MAX];
    int started[SIM_JOBS_MAX] = {0};
    for (int t = 1; t < n && t < SIM_JOBS_MAX; t++)
        started[t] = pthread_create(&tid[t], NULL, fn, at + (size_t)t * size) == 0;
    if (n > 0)
        fn(at);
    for (int t = 1; t < n; t++)
        if (t < SIM_JOBS_MAX && started[t])
            pthread_join(tid[t], NULL);
        else
            fn(at + (size_t)t * size);
}
