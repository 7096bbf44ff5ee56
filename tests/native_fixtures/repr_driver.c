/* repr_driver.c - prints qf_repr_double (native/common/qf_repr.c) of every number read from
 * stdin (one C99 hex float "%a" per line), one line each; for tests/test_native_repr.py. */
#include <stdio.h>
#include <stdlib.h>

#include "qf_repr.h"

int main(void) {
    char line[128], out[64];
    while (fgets(line, sizeof line, stdin)) {
        double x = strtod(line, NULL);
        puts(qf_repr_double(x, out, sizeof out));
    }
    return 0;
}
