/* token.c - the bearer token of the control endpoints: a file goniod
 * creates on first start (O_EXCL, mode 0600, 32 bytes from getrandom as
 * hex) and reads on every later one. */
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <sys/random.h>
#include <sys/stat.h>
#include <unistd.h>

#include "token.h"

static int create(const char *path, char *err, size_t errlen)
{
    unsigned char raw[32];
    char hex[2 * sizeof raw + 2];
    if (getrandom(raw, sizeof raw, 0) != (ssize_t)sizeof raw) {
        snprintf(err, errlen, "token: no random bytes: %s", strerror(errno));
        return -1;
    }
    for (size_t i = 0; i < sizeof raw; i++)
        snprintf(hex + 2 * i, 3, "%02x", raw[i]);
    strcat(hex, "\n");
    int fd = open(path, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
    if (fd < 0)
        return errno == EEXIST ? 0 : (snprintf(err, errlen, "token file %s: %s", path, strerror(errno)), -1);
    ssize_t n = write(fd, hex, strlen(hex));
    int bad = n != (ssize_t)strlen(hex) || fsync(fd);
    int why = n >= 0 && n != (ssize_t)strlen(hex) ? ENOSPC : errno; /* a short write sets no errno */
    if (close(fd) && !bad)
        bad = 1, why = errno;
    if (bad) {
        snprintf(err, errlen, "token file %s: %s", path, strerror(why));
        unlink(path);
        return -1;
    }
    return 0;
}

int gd_token_read(const char *path, char *token, size_t cap, int *shared, char *err, size_t errlen)
{
    if (cap < 17) {
        snprintf(err, errlen, "token: a buffer of %zu bytes holds no token (16 characters at least)", cap);
        return -1;
    }
    FILE *f = fopen(path, "r");
    struct stat st;
    if (!f || fstat(fileno(f), &st)) {
        snprintf(err, errlen, "token file %s: %s", path, strerror(errno));
        if (f)
            fclose(f);
        return -1;
    }
    if (S_ISDIR(st.st_mode)) {
        snprintf(err, errlen, "token file %s is a directory", path);
        fclose(f);
        return -1;
    }
    *shared = (st.st_mode & 077) != 0;
    char line[256] = "";
    int ok = fgets(line, sizeof line, f) != NULL;
    fclose(f);
    line[strcspn(line, " \t\r\n")] = '\0';
    if (!ok || strlen(line) < 16 || strlen(line) >= cap) {
        snprintf(err, errlen, "token file %s: needs one token of 16 to %zu characters", path, cap - 1);
        return -1;
    }
    snprintf(token, cap, "%s", line);
    return 0;
}

/* An existing token file as the start takes it: one token, private. */
static int usable(const char *path, char *token, size_t cap, char *err, size_t errlen)
{
    int shared;
    if (gd_token_read(path, token, cap, &shared, err, errlen))
        return -1;
    if (shared) {
        snprintf(err, errlen, "token file %s is readable by others: chmod 600 it", path);
        return -1;
    }
    return 0;
}

int gd_token_load(const char *path, char *token, size_t cap, char *err, size_t errlen)
{
    return create(path, err, errlen) || usable(path, token, cap, err, errlen) ? -1 : 0;
}

int gd_token_check(const char *path, char *err, size_t errlen)
{
    char token[256];
    if (access(path, F_OK) && errno == ENOENT)
        return 0; /* the start creates it */
    return usable(path, token, sizeof token, err, errlen);
}
