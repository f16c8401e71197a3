/* mock_lag.h - a status that shows the past. A controller refreshes its
 * status on its own cycle, so what a client reads can lag the motion: the
 * mocks note every change of their status word (and alarm code) with its
 * time, and answer reads with the state as it was `lag` seconds before. */
#ifndef MOCK_LAG_H
#define MOCK_LAG_H

#define MOCK_LAG_N 64

typedef struct {
    double t;      /* real time of the change */
    unsigned word; /* the status word from then on */
    long code;     /* the alarm code from then on */
} mock_lag_entry;

typedef struct {
    double lag; /* seconds, >= 0 */
    int n;      /* entries in e, oldest first */
    mock_lag_entry e[MOCK_LAG_N];
} mock_lag;

/* Start a history at time t with the state (word, code). Never fails. */
void mock_lag_init(mock_lag *l, double lag_s, double t, unsigned word, long code);

/* The state became (word, code) at time t (a t earlier than the last
 * change counts as the last change's time). Changes older than the lag
 * window are forgotten; more than MOCK_LAG_N changes within one window
 * drop the oldest. Never fails. */
void mock_lag_note(mock_lag *l, double t, unsigned word, long code);

/* The state as it read at time t - lag (before the first change: the
 * state the history started with). Never fails. */
void mock_lag_read(const mock_lag *l, double t, unsigned *word, long *code);

#endif
