/*
 * sea_bridge_model.h - the native SeaPlantBridge: SeaPlant's inputs and outputs,
 * served by a rig over UDP (protocol version 2, sea_fmu/hil/protocol.py), the C
 * twin of sea_fmu/hil/bridge.py's BridgeClient and fmu_src/seafmu_bridge.py.
 *
 * The datagrams are sea_fmu/hil/c/hil_protocol.c's (HMAC-SHA256: sha256.c), the OS
 * calls sea_bridge_link.c's; sea_bridge_fmu.c is the client and the FMU hooks.
 */
#ifndef SEA_BRIDGE_MODEL_H
#define SEA_BRIDGE_MODEL_H

#include <stdint.h>

#include "hil_protocol.h"
#include "sea_bridge_link.h"

/* The bridge holds a socket and settable strings (host, key_file): fmu_core.h hooks. */
#define MODEL_RESOURCES 1
#define MODEL_NO_FMU_STATE "the state of a hardware rig cannot be saved or restored"

/* sea_fmu.hil.bridge: MAX_TIMEOUT [s], MAX_MISSED, MAX_HELLO_WAIT [s], MISSED_KEPT. */
#define SEA_BRIDGE_MAX_TIMEOUT 30.0
#define SEA_BRIDGE_MAX_MISSED 1000
#define SEA_BRIDGE_MAX_HELLO_WAIT 30.0
#define SEA_BRIDGE_MISSED_KEPT SEA_BRIDGE_MAX_MISSED
/* Longest host name and key file path the FMU takes [bytes]. */
#define SEA_BRIDGE_HOST_MAX 255
#define SEA_BRIDGE_PATH_MAX 4095

/* sea_fmu.hil.bridge.BridgeStats. */
typedef struct {
    int sent, received, missed, late, in_a_row, max_in_a_row, rejected, bad_tag, duplicates;
    double rtt_last;  /* [s] */
} SeaBridgeStats;

typedef struct {
    char host[SEA_BRIDGE_HOST_MAX + 1];
    char key_file[SEA_BRIDGE_PATH_MAX + 1];
    SeaLink link;
    SeaHilKey key;
    int port, max_missed;
    double timeout;             /* [s] */
    int has_session, stopped;   /* a HELLO was answered; a STOP was sent since */
    uint64_t session;
    uint32_t seq, last_status;
    SeaBridgeStats stats;
    uint32_t missed[SEA_BRIDGE_MISSED_KEPT];  /* seqs without a reply, oldest first */
    int n_missed;
} SeaBridge;

#endif /* SEA_BRIDGE_MODEL_H */
