/* MbTypeSource: Integer, Boolean and String outputs (masterbench case types). */
#ifndef MBTYPESOURCE_H
#define MBTYPESOURCE_H

#include "qfmu.h"

typedef struct {
    int count;                  /* output Integer: accepted steps so far */
    int odd;                    /* output Boolean: count is odd */
    char label[QF_STRING_MAX];  /* output String: "step <count>" */
} ModelData;

#endif
