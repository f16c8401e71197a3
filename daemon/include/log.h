/* log.h - goniod's log: one line per message on stderr, with a level.
 * Under systemd (JOURNAL_STREAM set) each line starts with the syslog
 * priority "<N>" so the journal keeps the level; on a terminal it starts
 * with the UTC time. Thread-safe (one fprintf per line). */
#ifndef GD_LOG_H
#define GD_LOG_H

enum { GD_LOG_ERROR, GD_LOG_WARNING, GD_LOG_INFO, GD_LOG_DEBUG };

/* Messages above level are dropped (default GD_LOG_INFO). Never fails. */
void gd_log_level(int level);

/* One line at level (GD_LOG_ERROR to GD_LOG_DEBUG; any other is dropped),
 * the message cut at 1023 bytes. Never fails: a write to stderr that fails
 * is not reported. */
void gd_log(int level, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

#endif
