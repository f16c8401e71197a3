/* store_int.h - the store's connection, shared by store.c (writes, schema)
 * and store_read.c (the API's reads). Internal to daemon/. */
#ifndef GD_STORE_INT_H
#define GD_STORE_INT_H

#include <sqlite3.h>

#include "store.h"

struct gd_store {
    sqlite3 *db;
};

#endif
