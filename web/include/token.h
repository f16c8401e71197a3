/* token.h - the bearer token file of goniod's control endpoints: goniod
 * creates it, clients (the CLI) read it. Apart from http.h so that a
 * client needs none of the daemon's headers. */
#ifndef GD_TOKEN_H
#define GD_TOKEN_H

#include <stddef.h>

/* The token in path, created with 32 random bytes (hex) and mode 0600 when
 * the file does not exist. 0, or -1 with a message: no random bytes, the
 * file cannot be created or written ("token file PATH: <errno text>"; a
 * half-written one is removed), or an existing one that gd_token_read
 * refuses or that others may read. */
int gd_token_load(const char *path, char *token, size_t cap, char *err, size_t errlen);

/* What gd_token_load would refuse, without creating anything: 0 when the
 * file is absent (it would be created) or holds a usable private token;
 * -1 with the reason (a directory, readable by others, no token, or it
 * cannot be opened). */
int gd_token_check(const char *path, char *err, size_t errlen);

/* The token in an existing file (for clients); *shared is set when others
 * than the owner may read the file. 0, or -1 with a message: the file
 * cannot be opened ("token file PATH: <errno text>"), is a directory, or
 * its first line holds no token of 16 to cap - 1 characters. */
int gd_token_read(const char *path, char *token, size_t cap, int *shared, char *err, size_t errlen);

#endif
