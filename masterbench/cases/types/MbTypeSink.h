/* MbTypeSink: Integer, Boolean and String inputs (masterbench case types). */
#ifndef MBTYPESINK_H
#define MBTYPESINK_H

#include "qfmu.h"

typedef struct {
    int count_in;                  /* input Integer */
    int odd_in;                    /* input Boolean */
    char label_in[QF_STRING_MAX];  /* input String */
    double count_seen;             /* output Real: count_in */
    double ok;                     /* output Real: 1 when odd_in and label_in agree with count_in, else 0 */
} ModelData;

#endif
