/*  Data shared by the two halves of the adapter, both in libtfsiFoam.so, so
    that one process-wide instance of each connects them:

    PenaltyData  the penalty data of the current advance, per local cell:
                 written by the tfsiCoupling functionObject, read by the
                 tfsiPenalty fvOption;
    EnergyTerms  what T's equation was last assembled with: written by the
                 fvOption when it adds its terms to T's equation (the last
                 assembly of a step is the one solved), read by the
                 functionObject for the step's heat balance. */
#ifndef tfsiPenaltyData_H
#define tfsiPenaltyData_H

#include "scalarField.H"
#include "vectorField.H"
#include "List.H"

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


//- T's equation, kinematic (divided by rho c), as buoyantBoussinesqPimpleFoam
//  assembles it:
//      ddt(T) + div(phi, T) - laplacian(alphaEff, T) = S + chi/eps (T_s - T)
//  less chi ddt(T) with heatStorage no.
struct EnergyTerms
{
    //- Time index of the last assembly (-1: none yet)
    label timeIndex = -1;
    //- The penalty relaxation time eps (s)
    scalar relaxationTime = 0;
    //- Whether T's equation keeps all of ddt(T) (heatStorage yes) or
    //  (1 - chi) of it
    bool heatStorage = true;
    //- Heat made inside, per local cell (K/s): the viscous dissipation
    scalarField source;
    //- Per patch: the volumetric flux phi (m3/s) of the convection term and
    //  alphaEff (m2/s) of the laplacian on the boundary faces (empty for
    //  coupled patches)
    List<scalarField> boundaryFlux;
    List<scalarField> boundaryDiffusivity;

    static EnergyTerms& get();
};

} // namespace tfsi
} // namespace Foam

#endif
