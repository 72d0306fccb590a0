/* Name-table width: tables are char arrays (pure read-only data, no relocated pointers). */
#ifndef AEROCTL_CORE_NAMES_H
#define AEROCTL_CORE_NAMES_H
#define CORE_NAME_LEN 24
#endif
