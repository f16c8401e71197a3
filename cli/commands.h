/* commands.h - the gonio subcommands and what they share. */
#ifndef CLI_COMMANDS_H
#define CLI_COMMANDS_H

#include <stddef.h>

#include "settings.h"

/* Every message buffer of the CLI. The longest message it holds is a URL
 * (up to 1023 bytes) or an output file name (up to 1099) with the reason
 * after it; the messages of sim/, fit/ and the token file fit well within. */
#define CLI_ERRLEN 1200

/* `gonio sim ARGS`: exit status 0, 1 (runtime failure) or 2 (bad input). */
int cmd_sim(int argc, char **argv);

/* `gonio fit ARGS`: 0 (converged or at a bound), 1 (fit failed, iteration
 * limit, or an output not written) or 2 (bad input). */
int cmd_fit(int argc, char **argv);

/* `gonio scan COMMAND`: a client of goniod's HTTP API; 0, 1 (the request
 * failed) or 2 (bad usage). */
int cmd_scan(int argc, char **argv);

/* `gonio export ID --db FILE [--out DIR] [--force]`: a stored scan's files
 * from goniod's database, read-only; 0, 1 (a file not written: the ones
 * before it stay) or 2 (bad usage, no such scan, a database it cannot
 * read). */
int cmd_export(int argc, char **argv);

/* Scene options (--key value or --key=value, --scene FILE) into st; keys
 * listed in extra (NULL-terminated) are returned in extra_val instead. */
int cli_parse_scene_args(int argc, char **argv, settings *st, const char *const *extra, char **extra_val,
                         char *err, size_t errlen);

#endif
