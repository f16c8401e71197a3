/* main.c - the gonio command line: dispatch to a subcommand. */
#include <gsl/gsl_errno.h>
#include <stdio.h>
#include <string.h>

#include "commands.h"

static const char usage[] =
    "usage: gonio sim|fit|scan|export [options]   (gonio sim --help, gonio fit --help, gonio scan --help,\n"
    "       gonio export --help)\n";

int main(int argc, char **argv)
{
    /* The program's choice, not a library's (see goniod.c): GSL's errors
     * (only its own out-of-memory can reach them) come back as status codes. */
    gsl_set_error_handler_off();
    if (argc < 2) {
        fputs(usage, stderr);
        return 2;
    }
    if (!strcmp(argv[1], "sim"))
        return cmd_sim(argc - 2, argv + 2);
    if (!strcmp(argv[1], "fit"))
        return cmd_fit(argc - 2, argv + 2);
    if (!strcmp(argv[1], "scan"))
        return cmd_scan(argc - 2, argv + 2);
    if (!strcmp(argv[1], "export"))
        return cmd_export(argc - 2, argv + 2);
    if (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h")) {
        fputs(usage, stdout);
        return 0;
    }
    fprintf(stderr, "gonio: unknown command '%s' (try gonio --help)\n", argv[1]);
    return 2;
}
