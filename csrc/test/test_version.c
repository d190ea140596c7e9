#include "hd_version.h"

int main(void) { return hd_version() > 0 ? 0 : 1; }
