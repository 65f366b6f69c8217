/* The native plant FMU's truth field: the kernels' data arrays read from resources/field.bin
 * (hand-written; the file is written at build time by asteroid_hover.fmu.field_file, whose
 * docstring gives the layout).  Only numbers are read and checked here: the field's data were
 * worked out in Python (the harmonics' derivative rows, the polyhedron's edges and faces). */
#ifndef AH_FIELD_FILE_H
#define AH_FIELD_FILE_H

#include <stddef.h>
#include "ah_field.h"

#define AH_FIELD_FILE "field.bin"

/* Read the file at path into *f, its arrays in one block *data (the caller frees it): 0, or -1
 * with msg saying what is wrong (f and *data then untouched). */
int ah_field_read(const char *path, AhField *f, void **data, char *msg, size_t n);

/* The folder path of an FMU's resource location (FMI 2.0: a file URI, "file:///C:/x" or
 * "file:/x", percent-decoded; FMI 3.0: a path) with a trailing '/': 0, or -1 (not a local folder). */
int ah_resource_folder(const char *location, int uri, char *out, size_t n);

#endif
