/*  fvOption tfsiPenalty: the fictitious-domain penalty of the coupled solid,
    implicit, in the kinematic form of buoyantBoussinesqPimpleFoam:

        U:  chi/eps (U_s - U)      (Sp = -chi/eps on the diagonal, Su = chi U_s/eps)
        T:  chi/eps (T_s - T)

    with eps = penaltyRelaxationTime (s) and chi, U_s, T_s from the
    coordinator (tfsiCoupling functionObject). Optionally adds the viscous
    dissipation 2 nu/Cp symm(grad U):symm(grad U) to T, which this solver's
    energy equation lacks. heatStorage no takes the penalised water's heat
    storage out of T's equation, chi (T - T_old)/dt (Euler, the only ddt
    scheme the coupling allows), leaving the overlap's storage to the solid.

    system/fvOptions:
        tfsi
        {
            type                  tfsiPenalty;
            penaltyRelaxationTime 1e-6;
            velocityField         U;      // optional
            temperatureField      T;      // optional
            viscousHeating        yes;    // optional, needs nu and Cp
            nu                    1e-3;   // m2/s
            Cp                    4200;   // J/(kg K)
            heatStorage           yes;    // optional (default yes)
        }
*/
#ifndef tfsiPenalty_H
#define tfsiPenalty_H

#include "fvOption.H"

namespace Foam
{
namespace fv
{

class tfsiPenalty
:
    public option
{
    scalar relaxationTime_;
    bool viscousHeating_;
    scalar nu_;
    scalar Cp_;
    bool heatStorage_;

public:

    TypeName("tfsiPenalty");

    tfsiPenalty
    (
        const word& name,
        const word& modelType,
        const dictionary& dict,
        const fvMesh& mesh
    );

    virtual ~tfsiPenalty() = default;

    using option::addSup;

    virtual void addSup(fvMatrix<vector>& eqn, const label fieldi);

    virtual void addSup(fvMatrix<scalar>& eqn, const label fieldi);

    virtual bool read(const dictionary& dict);
};

} // namespace fv
} // namespace Foam

#endif
