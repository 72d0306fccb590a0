/* Observer code shared by the float and fixed builds. */
#include "obs.h"

#include <string.h>

void obs_init(obs_state_t *s)
{
    memset(s, 0, sizeof *s);
}
