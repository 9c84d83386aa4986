/*  functionObject tfsiCoupling: OpenFOAM as the fluid participant of a TFSI
    coupled run (inverted control). OpenFOAM owns the time loop; this object
    blocks at the start of the run and at the end of every time step until the
    coordinator's next request, served by the Rust bridge on a background
    thread:

      advance (new step)   set the penalty data and the request's dt, let the
                           solver take the step
      advance (same step)  rewind to t_n (time state, fields and all their
                           old time levels), solve again with the request's dt
      commit               accept the step at the coordinator's t: it becomes
                           the new checkpoint
      finish               write the committed state and end the run

    Every advance may take its own dt (the coordinator cuts the last step to
    land on its end time and halves a step that did not converge): the
    checkpoint keeps OpenFOAM's whole TimeState, so that a repeated or
    shortened step sees the previous step's size (deltaT0, which the
    backward scheme reads) as the first attempt did. A step repeated with
    identical inputs gives bitwise-identical fields, whatever was tried in
    between. Each answer carries the step's heat balance (T's equation's
    terms as the finite volumes count them, W per unit depth) and the bounds
    of the temperature data (tfsi_protocol::diagnostics). In parallel the
    master gathers the cells and scatters the inputs.

    system/controlDict:
        libs ("libtfsiFoam.so");
        runTimeModifiable false;
        functions
        {
            tfsi
            {
                type      tfsiCoupling;
                libs      ("libtfsiFoam.so");
                rho       1000;        // kg/m3: pressure out = rho * p (Pa)
                Cp        4200;        // J/(kg K): penalty heat, heat balance
                penaltyRelaxationTime 1e-6;    // s: fluid.pvd's densities
            }
        }
*/
#ifndef tfsiCoupling_H
#define tfsiCoupling_H

#include "fvMeshFunctionObject.H"
#include "globalIndex.H"
#include "volFields.H"
#include "surfaceFields.H"
#include "PtrList.H"
#include "FixedList.H"
#include "TimeState.H"

#include <chrono>
#include <cstdint>
#include <vector>

namespace Foam
{
namespace functionObjects
{

//- A field's values (internal, boundary, fixed gradients) and those of each
//  of its old time levels, to rewind a time step exactly.
template<class GeoField>
class FieldState
{
    typedef typename GeoField::value_type Type;

    struct Level
    {
        Field<Type> internal;
        List<Field<Type>> boundary;
        List<Field<Type>> gradients;
    };

    word name_;
    //- The current values, then the old time levels (old, old-old, ...)
    std::vector<Level> levels_;

public:
    explicit FieldState(const word& name) : name_(name) {}
    const word& name() const { return name_; }
    void save(const GeoField& f);
    void restore(GeoField& f) const;
};


class tfsiCoupling
:
    public fvMeshFunctionObject
{
    typedef std::chrono::steady_clock clock;

    // Settings
    scalar rho_;
    //- J/(kg K): the penalty heat and the heat balance (0: neither)
    scalar Cp_;
    scalar penaltyRelaxationTime_;
    word UName_;
    word TName_;
    word pName_;
    wordList checkpointNames_;

    // Cells of all ranks, in rank order (the registered order)
    globalIndex cells_;

    // Checkpoint at t_n
    scalar checkpointTime_;
    label checkpointIndex_;
    //- Time value, index, deltaT, deltaT0 and deltaTSave at t_n
    TimeState checkpointTimeState_;
    PtrList<FieldState<volScalarField>> scalarStates_;
    PtrList<FieldState<volVectorField>> vectorStates_;
    PtrList<FieldState<surfaceScalarField>> fluxStates_;

    // Protocol state
    bool solving_;      // a step was handed to the solver, not yet committed
    uint64_t step_;
    scalar stepDt_;     // its dt
    //- K the heat balance counts advected heat from (the request's)
    scalar referenceTemperature_;
    bool ended_;
    label stepsCommitted_;

    // Timings of the current advance
    clock::time_point solveStart_;
    double adapterSeconds_;

    // Bounds of the temperature data (K): the initial field and every
    // prescribed boundary temperature up to the committed step, and up to
    // the step being solved
    scalar committedLowest_;
    scalar committedHighest_;
    scalar stepLowest_;
    scalar stepHighest_;
    //- Whether the log says why the answers carry no heat balance
    bool noBalanceLogged_;

    autoPtr<volScalarField> solidFraction_;

    Time& time() { return const_cast<Time&>(time_); }

    void startBridge();

    //- With TFSI_FLUID_OUTPUT set: start DIR/fluid.pvd (the bridge writes
    //  it) with the initial fields.
    void startOutput();
    void saveCheckpoint();
    void restoreCheckpoint();

    //- Refuse ddt schemes whose state the checkpoint does not hold (only
    //  Euler and backward keep theirs in the fields' old time levels).
    void checkDdtSchemes() const;

    //- Widen [lo, hi] by T's prescribed boundary values now (fixedValue
    //  patches, and mixed ones where they prescribe the value), over all
    //  ranks.
    void widenByPrescribed(scalar& lo, scalar& hi) const;

    //- The step's heat balance [stored, boundary, source, exchanged] (W per
    //  unit depth) from T's equation as the fvOption recorded it and the
    //  solved fields; false when it cannot be had (no tfsiPenalty on T, or
    //  Cp not given). Collective.
    bool heatBalance(FixedList<scalar, 4>& balance) const;

    //- Serve requests until the solver has to take a step (true) or the run
    //  ends (false).
    bool serve();

    //- The cells' velocity (u_x, u_y interleaved per cell, as the protocol
    //  sends it), T and p (in Pa) gathered on the master, in global cell
    //  order (empty on the other ranks).
    void gatherFields
    (
        std::vector<double>& velocity,
        List<scalar>& T,
        List<scalar>& p
    ) const;

    //- Gather U, T, p, the heat balance and the temperature bounds and
    //  answer the pending advance.
    void replyAdvance(double solveSeconds);

    //- Master: reply; errors in the reply itself are fatal.
    void replyOk();
    void replyFailed(const string& message);

    tfsiCoupling(const tfsiCoupling&) = delete;
    void operator=(const tfsiCoupling&) = delete;

public:

    TypeName("tfsiCoupling");

    tfsiCoupling
    (
        const word& name,
        const Time& runTime,
        const dictionary& dict
    );

    virtual ~tfsiCoupling() = default;

    virtual bool read(const dictionary& dict);
    virtual bool execute();
    virtual bool write();
    virtual bool end();
};

} // namespace functionObjects
} // namespace Foam

#endif
