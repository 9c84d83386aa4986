#include "tfsiPenalty.H"
#include "tfsiPenaltyData.H"
#include "fvMatrices.H"
#include "fvmSup.H"
#include "fvcGrad.H"
#include "volFields.H"
#include "addToRunTimeSelectionTable.H"

namespace Foam
{
namespace fv
{
    defineTypeNameAndDebug(tfsiPenalty, 0);
    addToRunTimeSelectionTable(option, tfsiPenalty, dictionary);
}
}


Foam::fv::tfsiPenalty::tfsiPenalty
(
    const word& name,
    const word& modelType,
    const dictionary& dict,
    const fvMesh& mesh
)
:
    option(name, modelType, dict, mesh),
    relaxationTime_(0),
    viscousHeating_(false),
    nu_(0),
    Cp_(0),
    heatStorage_(true)
{
    read(dict);
}


bool Foam::fv::tfsiPenalty::read(const dictionary& dict)
{
    // The coefficients may sit directly in the entry or in tfsiPenaltyCoeffs.
    const dictionary& c = coeffs_;
    relaxationTime_ = c.get<scalar>("penaltyRelaxationTime");
    if (!(relaxationTime_ > 0))
    {
        FatalIOErrorInFunction(c)
            << "penaltyRelaxationTime must be positive (s), got "
            << relaxationTime_ << exit(FatalIOError);
    }
    fieldNames_.setSize(2);
    fieldNames_[0] = c.lookupOrDefault<word>("velocityField", "U");
    fieldNames_[1] = c.lookupOrDefault<word>("temperatureField", "T");
    applied_.setSize(fieldNames_.size(), false);
    viscousHeating_ = c.lookupOrDefault<Switch>("viscousHeating", false);
    if (viscousHeating_)
    {
        nu_ = c.get<scalar>("nu");
        Cp_ = c.get<scalar>("Cp");
        if (!(nu_ > 0) || !(Cp_ > 0))
        {
            FatalIOErrorInFunction(c)
                << "viscousHeating needs positive nu (m2/s) and Cp (J/(kg K)),"
                << " got nu " << nu_ << ", Cp " << Cp_ << exit(FatalIOError);
        }
    }
    heatStorage_ = c.lookupOrDefault<Switch>("heatStorage", true);
    Info<< "    tfsiPenalty: relaxation time " << relaxationTime_ << " s on "
        << fieldNames_ << ", viscous heating "
        << (viscousHeating_ ? "on" : "off") << ", heat storage in the overlap "
        << (heatStorage_ ? "on" : "off (left to the solid)") << endl;
    return true;
}


namespace
{

const Foam::tfsi::PenaltyData& checkedData(const Foam::fvMesh& mesh)
{
    const Foam::tfsi::PenaltyData& d = Foam::tfsi::PenaltyData::get();
    if (d.ready && d.chi.size() != mesh.nCells())
    {
        FatalErrorInFunction
            << "penalty data for " << d.chi.size() << " cells, the mesh has "
            << mesh.nCells() << Foam::exit(Foam::FatalError);
    }
    return d;
}

} // namespace


void Foam::fv::tfsiPenalty::addSup(fvMatrix<vector>& eqn, const label fieldi)
{
    const tfsi::PenaltyData& d = checkedData(mesh_);
    if (!d.ready)
    {
        return;
    }
    volScalarField::Internal coeff
    (
        IOobject(name_ + ":coeff", mesh_.time().timeName(), mesh_),
        mesh_,
        dimensionedScalar(dimless/dimTime, Zero)
    );
    coeff.field() = d.chi/relaxationTime_;

    volVectorField::Internal su
    (
        IOobject(name_ + ":Su", mesh_.time().timeName(), mesh_),
        mesh_,
        dimensionedVector(eqn.dimensions()/dimVolume, Zero)
    );
    su.field() = coeff.field()*d.velocity;

    eqn += su;
    eqn -= fvm::Sp(coeff, eqn.psi());
}


void Foam::fv::tfsiPenalty::addSup(fvMatrix<scalar>& eqn, const label fieldi)
{
    const tfsi::PenaltyData& d = checkedData(mesh_);

    volScalarField::Internal su
    (
        IOobject(name_ + ":Su", mesh_.time().timeName(), mesh_),
        mesh_,
        dimensionedScalar(eqn.dimensions()/dimVolume, Zero)
    );
    if (viscousHeating_)
    {
        const volVectorField& U =
            mesh_.lookupObject<volVectorField>(fieldNames_[0]);
        su.field() =
            (2*nu_/Cp_)*magSqr(symm(fvc::grad(U)))().primitiveField();
    }
    if (!d.ready)
    {
        eqn += su;
        return;
    }
    volScalarField::Internal coeff
    (
        IOobject(name_ + ":coeff", mesh_.time().timeName(), mesh_),
        mesh_,
        dimensionedScalar(dimless/dimTime, Zero)
    );
    coeff.field() = d.chi/relaxationTime_;
    su.field() += coeff.field()*d.temperature;
    if (!heatStorage_)
    {
        // + chi (T - T_old)/dt cancels that share of ddt(T): the cell
        // keeps (1 - chi)/dt on its diagonal, never negative.
        const scalar dt = mesh_.time().deltaTValue();
        const volScalarField& T = eqn.psi();
        su.field() -= d.chi/dt*T.oldTime().primitiveField();
        coeff.field() -= d.chi/dt;
    }

    eqn += su;
    eqn -= fvm::Sp(coeff, eqn.psi());
}
