/* notify.h - the systemd readiness protocol (Type=notify) without
 * libsystemd: a datagram such as "READY=1" to the socket in $NOTIFY_SOCKET
 * (a path, or "@name" in the abstract namespace). A no-op outside systemd. */
#ifndef GD_NOTIFY_H
#define GD_NOTIFY_H

/* Send state ("READY=1", "STOPPING=1", "STATUS=..."). 0 sent or nothing to
 * do, -1 on a socket error. */
int gd_notify(const char *state);

#endif
