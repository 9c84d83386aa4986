/*  fvOption tfsiPenalty: the fictitious-domain penalty of the coupled solid,
    implicit, in the kinematic form of buoyantBoussinesqPimpleFoam:

        U:  chi/eps (U_s - U)      (Sp = -chi/eps on the diagonal, Su = chi U_s/eps)
        T:  chi/eps (T_s - T)

    with eps = penaltyRelaxationTime (s) and chi, U_s, T_s from the
    coordinator (tfsiCoupling functionObject). Optionally adds the viscous
    dissipation 2 nu/Cp symm(grad U):symm(grad U) to T, which this solver's
    energy equation lacks. heatStorage no takes the penalised water's heat
    storage out of T's equation, chi ddt(T) in the case's ddt scheme (chi
    (T - T_old)/dt with Euler), leaving the overlap's storage to the solid.
    Each time it adds its terms to T's equation it records what that
    equation was assembled with (tfsi::EnergyTerms: its source, the boundary
    flux and diffusivity, eps), from which tfsiCoupling reports the step's
    heat balance.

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
            solidDilatation       no;     // optional (default no)
        }

    solidDilatation yes keeps chi div u_s (1/s, the solid velocity's discrete
    divergence, face by face like the pressure equation's flux of HbyA but
    with the covered cell's u_s on a face to an uncovered one) in the
    registered field tfsiSolidDilatation, the overlap's volume source in the
    continuity equation of tfsiBuoyantBoussinesqPimpleFoam (build.sh): div U
    = chi div u_s, so that the water the penalty ties to an expanding solid
    may expand with it. With div U = 0 there the pressure equation fights the
    penalty, and on a grid fitted to the solid that pressure, ~ u_s L/eps,
    drives the water at the solid's faces (docs/theory.md, §3). The field exists
    (zero) with the switch off, so the solver runs either way. With the
    switch on, the controlDict must name tfsiBuoyantBoussinesqPimpleFoam and
    p_rgh must have a fixed-pressure boundary (an outlet); the solver's
    "time step continuity errors" then measure div(phi), i.e. the source.
*/
#ifndef tfsiPenalty_H
#define tfsiPenalty_H

#include "fvOption.H"
#include "volFields.H"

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
    //- Whether solidDilatation_ follows the solid (else it stays zero)
    bool followSolidDilatation_;
    //- chi div u_s (1/s), the overlap's volume source in the continuity
    //  equation of tfsiBuoyantBoussinesqPimpleFoam (registered as
    //  tfsiSolidDilatation; zero until the first advance)
    volScalarField solidDilatation_;

    //- Update solidDilatation_ from the penalty data and U's boundary values
    void updateSolidDilatation(const volVectorField& U);

    //- Record T's equation's terms (tfsi::EnergyTerms) with this source
    //  (K/s per cell)
    void recordEnergyTerms(const scalarField& source) const;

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
