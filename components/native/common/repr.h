/* Numbers in messages written as Python's repr(float) writes them, so that a
 * native block's log lines use the Python facade's words to the digit. */
#ifndef SLFM_REPR_H
#define SLFM_REPR_H

#include <stddef.h>

void repr_double(double v, char *buf, size_t n);

#endif
