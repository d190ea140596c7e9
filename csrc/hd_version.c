#include "hd_version.h"

int32_t hd_version(void) { return 100; }
