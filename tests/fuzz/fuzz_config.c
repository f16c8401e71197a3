/* fuzz_config.c - goniod's INI config (daemon/config.c with inih and every
 * driver's check-only open): any text is loaded or refused with a message
 * naming the file and line. */
#include <stdio.h>

#include "config.h"
#include "fuzz.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char *text = fuzz_text(data, size), err[GD_ERRLEN] = "";
    if (!text)
        return 0;
    gd_config c;
    if (gd_config_load(&c, "fuzz.ini", text, err, sizeof err) == 0)
        gd_config_free(&c);
    else if (strncmp(err, "fuzz.ini", 8))
        abort(); /* every refusal names the file */
    free(text);
    return 0;
}
