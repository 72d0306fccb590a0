/* board_storage.h: the core's storage callback tables (gains, replay floor) onto board.h's raw gain slots and replay region, for every board. */
#ifndef AEROCTL_BOARD_STORAGE_H
#define AEROCTL_BOARD_STORAGE_H

#include "gains.h"
#include "replay_store.h"

/* Filled from the board after board_init() (the sizes come from board_get_gain_slot_bytes()
 * and board_get_replay_region_bytes()). The core keeps a pointer to the gains table
 * (app_params_t.storage): the caller stores the value somewhere that lives as long. */
gains_storage_t board_gain_storage(void);
replay_storage_t board_replay_storage(void);

#endif
