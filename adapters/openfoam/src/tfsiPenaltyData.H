/*  The penalty data of the current advance, per local cell: written by the
    tfsiCoupling functionObject, read by the tfsiPenalty fvOption. Both live
    in libtfsiFoam.so, so one process-wide instance connects them. */
#ifndef tfsiPenaltyData_H
#define tfsiPenaltyData_H

#include "scalarField.H"
#include "vectorField.H"

namespace Foam
{
namespace tfsi
{

struct PenaltyData
{
    //- Solid indicator chi = penalty_weight / cell area (0..1)
    scalarField chi;
    //- Solid velocity (covered-part average), m/s
    vectorField velocity;
    //- Solid temperature, K
    scalarField temperature;
    //- Set once the first advance has arrived
    bool ready = false;

    static PenaltyData& get();
};

} // namespace tfsi
} // namespace Foam

#endif
