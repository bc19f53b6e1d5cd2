/* Composite layer of a fused FMU (cosim export --fmu): several components of a scenario,
 * each one rt_instance of the unchanged runtime core (runtime.c) over its own generated
 * model, stepped together in the scenario's Gauss-Seidel order inside one FMU.
 *
 * The fused FMU presents itself to the FMI layer (fmi2.c, compiled unchanged through
 * fused_fmi2.c with the renames of composite_rename.h) as one RT_DISCRETE model whose
 * states are the concatenated component states (the components' x arrays point into the
 * composite's x), whose parameters are the concatenated component parameters followed by
 * every component's step (h_int / Ts), and whose sample time is the scenario's step.
 * The generated fused_model.c provides the composite rt_model_info, the component table
 * and the exchange (cx_exchange_plan). */
/* Contract with fmi2.c (kept unchanged, hardened elsewhere): besides the renamed functions
 * below it may call rt_log, rt_mode_name, rt_classify, rt_var_name, rt_var_type,
 * rt_type_name, rt_find_kind, rt_kind_var_name (lookups in the variable table), rt_n_vr, rt_n_der,
 * rt_invalidate, rt_state_size/_write/_check on the composite instance (cosim export checks
 * this with nm after compiling), and touch S->t, S->h, S->u, S->p, S->x (read), S->mode,
 * S->x0_pending, S->log_mask directly; S->data belongs to the composite layer. */
#ifndef SIP_COMPOSITE_H
#define SIP_COMPOSITE_H

#include "runtime.h"

typedef struct {
    const char* name;    /* instance name in the scenario, e.g. "plant" */
    const rt_model* m;   /* the component's generated model (rt_model_info renamed) */
    int x_offset;        /* first state in the composite x */
    int p_offset;        /* first parameter in the composite p */
    int step_index;      /* index of the component's h_int / Ts in the composite p */
} cx_component;

typedef struct {
    rt_instance S;       /* first member: an rt_instance* of a component converts back */
    rt_instance* parent; /* the composite instance */
    int index;
    double t_good;       /* the component's time before a fused step (rolled back on failure) */
} cx_sub;

extern const cx_component cx_components[];
extern const int cx_n_components;

/* Generated: copy the composite inputs into the components, then read outputs and set
 * inputs in the scenario's order, then fill the composite outputs. RT_OK or RT_ERROR. */
int cx_exchange_plan(rt_instance* S, cx_sub* c);

/* The functions of runtime.h that the composite implements itself (fmi2.c calls them under
 * the rt_ names, see composite_rename.h); the others of runtime.h work on the composite
 * instance unchanged (value references, logging, FMU state layout). */
int cx_alloc_arrays(rt_instance* S, const char* resource_location);
void cx_free_arrays(rt_instance* S);
void cx_set_defaults(rt_instance* S);
int cx_ensure_x0(rt_instance* S);
int cx_check_parameters(rt_instance* S);
int cx_derivatives(rt_instance* S);
int cx_outputs(rt_instance* S);
int cx_get_real(rt_instance* S, unsigned vr, double* value);
int cx_do_step(rt_instance* S, double t0, double H);
void cx_state_read(rt_instance* S, const void* buffer);

#endif
