#ifndef HD_VERSION_H
#define HD_VERSION_H
#include <stdint.h>
/* Version of the diagnosis core: major * 10000 + minor * 100 + patch. Cannot fail. */
int32_t hd_version(void);
#endif
