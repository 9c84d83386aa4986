/* C ABI of the Rust bridge (adapters/openfoam/bridge/src/ffi.rs).
   Every function returns 0 (or a request kind) on success and TFSI_ERROR
   with a NUL-terminated message in err on failure. */
#ifndef TFSI_BRIDGE_H
#define TFSI_BRIDGE_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define TFSI_ADVANCE 1
#define TFSI_COMMIT 2
#define TFSI_FINISH 3
#define TFSI_ERROR (-1)

typedef struct
{
    int32_t kind;
    uint32_t iteration;
    uint64_t step;
    double t;
    double dt;
    /* K the heat balance counts advected heat from (0 if not sent) */
    double reference_temperature;
} TfsiRequest;

int tfsi_bridge_start(uint64_t n_points, const double* points_xy,
                      uint64_t n_cells, const uint64_t* offsets,
                      const uint64_t* nodes, char* err, size_t err_len);

/* Returns 1 if TFSI_FLUID_OUTPUT is set and DIR/fluid.pvd was started with
   the initial state, 0 if it is unset. */
int tfsi_bridge_start_output(uint64_t n_cells, const double* velocity,
                             const double* temperature,
                             const double* pressure, double t,
                             uint64_t write_every, double density,
                             double specific_heat,
                             double penalty_relaxation_time, char* err,
                             size_t err_len);

int tfsi_bridge_wait(TfsiRequest* request, uint64_t n_cells, double* chi,
                     double* velocity, double* temperature, double* fraction,
                     char* err, size_t err_len);

/* heat_balance: [stored, boundary, source, exchanged] (W per unit depth)
   or NULL (not sent); temperature_bounds: [lowest, highest] (K) or NULL. */
int tfsi_bridge_reply_advance(uint64_t n_cells, const double* velocity,
                              const double* temperature,
                              const double* pressure,
                              const double* heat_balance,
                              const double* temperature_bounds,
                              double solve_seconds, double adapter_seconds,
                              char* err, size_t err_len);

int tfsi_bridge_reply_ok(char* err, size_t err_len);

int tfsi_bridge_reply_failed(const char* message, char* err, size_t err_len);

int tfsi_bridge_join(char* err, size_t err_len);

#ifdef __cplusplus
}
#endif

#endif
