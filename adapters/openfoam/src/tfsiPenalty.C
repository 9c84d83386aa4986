#include "tfsiPenalty.H"
#include "tfsiPenaltyData.H"
#include "fvMatrices.H"
#include "fvmSup.H"
#include "fvmDdt.H"
#include "fvcGrad.H"
#include "volFields.H"
#include "surfaceFields.H"
#include "syncTools.H"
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
    heatStorage_(true),
    followSolidDilatation_(false),
    solidDilatation_
    (
        IOobject
        (
            "tfsiSolidDilatation",
            mesh.time().timeName(),
            mesh,
            IOobject::NO_READ,
            IOobject::NO_WRITE
        ),
        mesh,
        dimensionedScalar(dimless/dimTime, Zero)
    )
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
    followSolidDilatation_ = c.lookupOrDefault<Switch>("solidDilatation", false);
    if (followSolidDilatation_)
    {
        // Only our build of the solver reads the source; Debian's would
        // run div U = 0 without a word.
        const word app =
            mesh_.time().controlDict().lookupOrDefault<word>("application", word::null);
        if (app != "tfsiBuoyantBoussinesqPimpleFoam")
        {
            FatalIOErrorInFunction(c)
                << "solidDilatation yes needs the application"
                << " tfsiBuoyantBoussinesqPimpleFoam (adapters/openfoam/build.sh),"
                << " the controlDict names '" << app << "'" << exit(FatalIOError);
        }
        // With no fixed pressure anywhere the solid's volume growth has
        // nowhere to go: the pressure equation has no solution, and the
        // reference cell would take it all.
        if
        (
            mesh_.foundObject<volScalarField>("p_rgh")
         && mesh_.lookupObject<volScalarField>("p_rgh").needReference()
        )
        {
            FatalIOErrorInFunction(c)
                << "solidDilatation yes needs a boundary of fixed pressure"
                << " (an outlet) for the water an expanding solid displaces;"
                << " this case's p_rgh has none" << exit(FatalIOError);
        }
    }
    Info<< "    tfsiPenalty: relaxation time " << relaxationTime_ << " s on "
        << fieldNames_ << ", viscous heating "
        << (viscousHeating_ ? "on" : "off") << ", heat storage in the overlap "
        << (heatStorage_ ? "on" : "off (left to the solid)")
        << ", continuity in the overlap "
        << (followSolidDilatation_ ? "div U = chi div u_s" : "div U = 0") << endl;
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


void Foam::fv::tfsiPenalty::updateSolidDilatation(const volVectorField& U)
{
    // The discrete divergence of the solid velocity, face by face like
    // fvc::flux(HbyA): where the penalty holds U = u_s, HbyA is u_s,
    // so this source is what keeps the pressure equation from fighting the
    // penalty inside an expanding solid. A face between a covered and an
    // uncovered cell takes the covered cell's u_s (the solid's own velocity,
    // not a mean with the water's), a boundary face U's boundary value (as
    // HbyA there: zero on the walls the rocks stand on).
    const tfsi::PenaltyData& d = tfsi::PenaltyData::get();
    const labelUList& own = mesh_.owner();
    const labelUList& nei = mesh_.neighbour();
    const surfaceVectorField& Sf = mesh_.Sf();
    const surfaceScalarField& w = mesh_.weights();

    auto faceVelocity = []
    (
        scalar wo, scalar chio, const vector& uo, scalar chin, const vector& un
    )
    {
        return chio > 0 && chin > 0 ? wo*uo + (1 - wo)*un
             : chio > 0 ? uo : un;
    };

    scalarField div(mesh_.nCells(), Zero);
    forAll(nei, facei)
    {
        const label o = own[facei], n = nei[facei];
        if (d.chi[o] > 0 || d.chi[n] > 0)
        {
            const scalar flux =
                faceVelocity
                (
                    w[facei], d.chi[o], d.velocity[o], d.chi[n], d.velocity[n]
                ) & Sf[facei];
            div[o] += flux;
            div[n] -= flux;
        }
    }

    // Coupled (processor, cyclic) faces: the neighbour cell's chi and u_s,
    // per boundary face, from OpenFOAM's own swap.
    scalarField chiNbr;
    vectorField usNbr;
    syncTools::swapBoundaryCellList(mesh_, d.chi, chiNbr);
    syncTools::swapBoundaryCellList(mesh_, d.velocity, usNbr);

    forAll(mesh_.boundary(), patchi)
    {
        const fvPatch& p = mesh_.boundary()[patchi];
        const labelUList& cells = p.faceCells();
        const vectorField& pSf = Sf.boundaryField()[patchi];
        const label offset = p.start() - mesh_.nInternalFaces();
        if (p.coupled())
        {
            const scalarField& pw = w.boundaryField()[patchi];
            forAll(cells, i)
            {
                const label o = cells[i], b = offset + i;
                if (d.chi[o] > 0 || chiNbr[b] > 0)
                {
                    div[o] +=
                        faceVelocity
                        (
                            pw[i], d.chi[o], d.velocity[o], chiNbr[b], usNbr[b]
                        ) & pSf[i];
                }
            }
        }
        else
        {
            const vectorField& Ub = U.boundaryField()[patchi];
            forAll(cells, i)
            {
                if (d.chi[cells[i]] > 0)
                {
                    div[cells[i]] += Ub[i] & pSf[i];
                }
            }
        }
    }
    solidDilatation_.primitiveFieldRef() = d.chi*div/mesh_.V().field();
}


void Foam::fv::tfsiPenalty::addSup(fvMatrix<vector>& eqn, const label fieldi)
{
    const tfsi::PenaltyData& d = checkedData(mesh_);
    if (!d.ready)
    {
        return;
    }
    if (followSolidDilatation_)
    {
        updateSolidDilatation(eqn.psi());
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


void Foam::fv::tfsiPenalty::recordEnergyTerms(const scalarField& source) const
{
    // The solver's names: phi is the flux of the convection term, alphaEff
    // the diffusivity of the laplacian (a registered temporary while T's
    // equation is assembled, which is when fvOptions(T) runs).
    tfsi::EnergyTerms& e = tfsi::EnergyTerms::get();
    if
    (
        !mesh_.foundObject<surfaceScalarField>("phi")
     || !mesh_.foundObject<volScalarField>("alphaEff")
    )
    {
        e.timeIndex = -1;
        return;
    }
    const surfaceScalarField& phi =
        mesh_.lookupObject<surfaceScalarField>("phi");
    const volScalarField& alphaEff =
        mesh_.lookupObject<volScalarField>("alphaEff");
    const fvBoundaryMesh& patches = mesh_.boundary();
    e.timeIndex = mesh_.time().timeIndex();
    e.relaxationTime = relaxationTime_;
    e.heatStorage = heatStorage_;
    e.source = source;
    e.boundaryFlux.setSize(patches.size());
    e.boundaryDiffusivity.setSize(patches.size());
    forAll(patches, patchi)
    {
        if (patches[patchi].coupled())
        {
            e.boundaryFlux[patchi].clear();
            e.boundaryDiffusivity[patchi].clear();
        }
        else
        {
            e.boundaryFlux[patchi] = phi.boundaryField()[patchi];
            e.boundaryDiffusivity[patchi] = alphaEff.boundaryField()[patchi];
        }
    }
}


void Foam::fv::tfsiPenalty::addSup(fvMatrix<scalar>& eqn, const label fieldi)
{
    const tfsi::PenaltyData& d = checkedData(mesh_);
    const volScalarField& T = eqn.psi();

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
    recordEnergyTerms(su.field());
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
        // + chi ddt(T), in the case's own ddt scheme, cancels that share of
        // the storage: the cell keeps (1 - chi) of it, never negative.
        volScalarField::Internal chi
        (
            IOobject(name_ + ":chi", mesh_.time().timeName(), mesh_),
            mesh_,
            dimensionedScalar(dimless, Zero)
        );
        chi.field() = d.chi;
        eqn += chi*fvm::ddt(T);
    }

    eqn += su;
    eqn -= fvm::Sp(coeff, T);
}
