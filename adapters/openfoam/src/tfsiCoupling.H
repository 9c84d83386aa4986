/*  functionObject tfsiCoupling: OpenFOAM as the fluid participant of a TFSI
    coupled run (inverted control). OpenFOAM owns the time loop; this object
    blocks at the start of the run and at the end of every time step until the
    coordinator's next request, served by the Rust bridge on a background
    thread:

      advance (new step)   set the penalty data, let the solver take the step
      advance (same step)  rewind to t_n, restore the fields, solve again
      commit               accept the step: it becomes the new checkpoint
      finish               write the committed state and end the run

    A step repeated with identical inputs gives bitwise-identical fields.
    In parallel the master gathers the cells and scatters the inputs.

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

#include <chrono>
#include <cstdint>
#include <vector>

namespace Foam
{
namespace functionObjects
{

//- A field's values (internal, boundary, fixed gradients) and those of its
//  old time, to rewind a time step exactly.
template<class GeoField>
class FieldState
{
    typedef typename GeoField::value_type Type;

    word name_;
    Field<Type> internal_;
    List<Field<Type>> boundary_;
    List<Field<Type>> gradients_;
    bool hasOld_ = false;
    Field<Type> oldInternal_;
    List<Field<Type>> oldBoundary_;
    List<Field<Type>> oldGradients_;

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
    PtrList<FieldState<volScalarField>> scalarStates_;
    PtrList<FieldState<volVectorField>> vectorStates_;
    PtrList<FieldState<surfaceScalarField>> fluxStates_;

    // Protocol state
    bool solving_;      // a step was handed to the solver, not yet committed
    uint64_t step_;
    bool ended_;
    label stepsCommitted_;

    // Timings of the current advance
    clock::time_point solveStart_;
    double adapterSeconds_;

    autoPtr<volScalarField> solidFraction_;

    Time& time() { return const_cast<Time&>(time_); }

    void startBridge();

    //- With TFSI_FLUID_OUTPUT set: start DIR/fluid.pvd (the bridge writes
    //  it) with the initial fields.
    void startOutput();
    void saveCheckpoint();
    void restoreCheckpoint();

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

    //- Gather U, T, p and answer the pending advance.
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
