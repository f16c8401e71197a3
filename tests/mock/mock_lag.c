/* mock_lag.c - the history behind a lagging status (see mock_lag.h). */
#include "mock_lag.h"

#include <string.h>

void mock_lag_init(mock_lag *l, double lag_s, double t, unsigned word, long code)
{
    l->lag = lag_s > 0 ? lag_s : 0;
    l->n = 1;
    l->e[0] = (mock_lag_entry){t, word, code};
}

/* Entries no read can reach any more: all but the newest older than t - lag. */
static void forget(mock_lag *l, double t)
{
    int k = 0;
    while (k + 1 < l->n && l->e[k + 1].t <= t - l->lag)
        k++;
    if (k > 0) {
        memmove(l->e, l->e + k, (size_t)(l->n - k) * sizeof l->e[0]);
        l->n -= k;
    }
}

void mock_lag_note(mock_lag *l, double t, unsigned word, long code)
{
    mock_lag_entry *last = &l->e[l->n - 1];
    if (last->word == word && last->code == code)
        return;
    if (t < last->t)
        t = last->t;
    forget(l, t);
    if (l->n == MOCK_LAG_N) {
        memmove(l->e, l->e + 1, (size_t)(l->n - 1) * sizeof l->e[0]);
        l->n--;
    }
    l->e[l->n++] = (mock_lag_entry){t, word, code};
}

void mock_lag_read(const mock_lag *l, double t, unsigned *word, long *code)
{
    int k = 0;
    while (k + 1 < l->n && l->e[k + 1].t <= t - l->lag)
        k++;
    *word = l->e[k].word;
    *code = l->e[k].code;
}
