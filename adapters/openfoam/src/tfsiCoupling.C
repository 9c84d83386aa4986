#include "tfsiCoupling.H"
#include "tfsiBridge.h"
#include "tfsiPenaltyData.H"
#include "fixedGradientFvPatchFields.H"
#include "fixedValueFvPatchFields.H"
#include "mixedFvPatchFields.H"
#include "fvcDdt.H"
#include "addToRunTimeSelectionTable.H"

#include <cstdlib>

namespace Foam
{
namespace functionObjects
{
    defineTypeNameAndDebug(tfsiCoupling, 0);
    addToRunTimeSelectionTable(functionObject, tfsiCoupling, dictionary);
}
}

namespace
{

const std::size_t messageSize = 8192;

double secondsSince(std::chrono::steady_clock::time_point t0)
{
    return std::chrono::duration<double>
    (
        std::chrono::steady_clock::now() - t0
    ).count();
}


// functionObjectList turns a FatalError during construction into a warning
// and runs on without the object, which here would be an uncoupled run with
// an endless endTime: end the process instead, on every rank.
[[noreturn]] void fail(const Foam::string& message)
{
    Foam::Serr
        << "\n--> FOAM FATAL ERROR: (tfsiCoupling) " << message.c_str()
        << "\n" << Foam::endl;
    Foam::UPstream::exit(1);
    std::exit(1);
}

// fixedGradient patches (fixedFluxPressure among them) keep a gradient that
// `==` does not restore; copy it explicitly. Surface fields have none.
template<class Type>
void saveGradients
(
    const Foam::FieldField<Foam::fvPatchField, Type>& bf,
    Foam::List<Foam::Field<Type>>& g
)
{
    g.setSize(bf.size());
    forAll(bf, patchi)
    {
        if (Foam::isA<Foam::fixedGradientFvPatchField<Type>>(bf[patchi]))
        {
            g[patchi] = Foam::refCast<const Foam::fixedGradientFvPatchField<Type>>
            (
                bf[patchi]
            ).gradient();
        }
    }
}

template<class Type>
void restoreGradients
(
    Foam::FieldField<Foam::fvPatchField, Type>& bf,
    const Foam::List<Foam::Field<Type>>& g
)
{
    forAll(bf, patchi)
    {
        if (Foam::isA<Foam::fixedGradientFvPatchField<Type>>(bf[patchi]))
        {
            Foam::refCast<Foam::fixedGradientFvPatchField<Type>>
            (
                bf[patchi]
            ).gradient() = g[patchi];
        }
    }
}

template<class Type>
void saveGradients
(
    const Foam::FieldField<Foam::fvsPatchField, Type>&,
    Foam::List<Foam::Field<Type>>& g
)
{
    g.clear();
}

template<class Type>
void restoreGradients
(
    Foam::FieldField<Foam::fvsPatchField, Type>&,
    const Foam::List<Foam::Field<Type>>&
)
{}

template<class Boundary, class Type>
void saveBoundary(const Boundary& bf, Foam::List<Foam::Field<Type>>& values)
{
    values.setSize(bf.size());
    forAll(bf, patchi)
    {
        values[patchi] = bf[patchi];
    }
}

template<class Boundary, class Type>
void restoreBoundary(Boundary& bf, const Foam::List<Foam::Field<Type>>& values)
{
    forAll(bf, patchi)
    {
        bf[patchi] == values[patchi];
    }
}

} // namespace


// * * * * * * * * * * * * * * * * FieldState  * * * * * * * * * * * * * * * //

template<class GeoField>
void Foam::functionObjects::FieldState<GeoField>::save(const GeoField& f)
{
    levels_.resize(f.nOldTimes() + 1);
    const GeoField* level = &f;
    for (std::size_t k = 0; k < levels_.size(); ++k)
    {
        if (k > 0)
        {
            level = &level->oldTime();
        }
        levels_[k].internal = level->primitiveField();
        saveBoundary(level->boundaryField(), levels_[k].boundary);
        saveGradients(level->boundaryField(), levels_[k].gradients);
    }
}


template<class GeoField>
void Foam::functionObjects::FieldState<GeoField>::restore(GeoField& f) const
{
    // The time has been set back already, so the first assignment moves the
    // (discarded) current values to old time and each old level one further
    // back; the saved levels then overwrite them. The solver's next access
    // in the step moves them once more, as after the checkpoint's own step.
    GeoField* level = &f;
    for (std::size_t k = 0; k < levels_.size(); ++k)
    {
        if (k > 0)
        {
            level = &level->oldTime();
        }
        level->primitiveFieldRef() = levels_[k].internal;
        restoreBoundary(level->boundaryFieldRef(), levels_[k].boundary);
        restoreGradients(level->boundaryFieldRef(), levels_[k].gradients);
    }
}


// * * * * * * * * * * * * * * * * tfsiCoupling * * * * * * * * * * * * * * //

Foam::functionObjects::tfsiCoupling::tfsiCoupling
(
    const word& name,
    const Time& runTime,
    const dictionary& dict
)
:
    fvMeshFunctionObject(name, runTime, dict),
    rho_(1),
    Cp_(0),
    penaltyRelaxationTime_(0),
    UName_("U"),
    TName_("T"),
    pName_("p"),
    checkpointNames_(),
    cells_(mesh_.nCells()),
    checkpointTime_(runTime.value()),
    checkpointIndex_(runTime.timeIndex()),
    checkpointTimeState_(runTime),
    solving_(false),
    step_(0),
    stepDt_(runTime.deltaTValue()),
    referenceTemperature_(0),
    ended_(false),
    stepsCommitted_(0),
    solveStart_(clock::now()),
    adapterSeconds_(0),
    committedLowest_(GREAT),
    committedHighest_(-GREAT),
    stepLowest_(GREAT),
    stepHighest_(-GREAT),
    noBalanceLogged_(false)
{
    read(dict);
    checkDdtSchemes();

    solidFraction_.reset
    (
        new volScalarField
        (
            IOobject
            (
                "solidFraction",
                runTime.timeName(),
                mesh_,
                IOobject::NO_READ,
                IOobject::AUTO_WRITE
            ),
            mesh_,
            dimensionedScalar(dimless, Zero)
        )
    );

    const volScalarField& T = mesh_.lookupObject<volScalarField>(TName_);
    committedLowest_ = gMin(T.primitiveField());
    committedHighest_ = gMax(T.primitiveField());
    widenByPrescribed(committedLowest_, committedHighest_);

    startBridge();
    startOutput();

    // The coordinator decides when the run ends (finish); a run that reached
    // endTime would call us in Time::run's "finished" branch, where a rewind
    // is ignored.
    time().setEndTime(runTime.value() + 1e9*runTime.deltaTValue());
    saveCheckpoint();
    serve();
}


bool Foam::functionObjects::tfsiCoupling::read(const dictionary& dict)
{
    fvMeshFunctionObject::read(dict);
    rho_ = dict.get<scalar>("rho");
    if (!(rho_ > 0))
    {
        FatalIOErrorInFunction(dict)
            << "rho must be positive (kg/m3), got " << rho_
            << exit(FatalIOError);
    }
    // For the penalty heat of fluid.pvd and the heat balance (0: neither).
    Cp_ = dict.lookupOrDefault<scalar>("Cp", 0);
    penaltyRelaxationTime_ = dict.lookupOrDefault<scalar>
    (
        "penaltyRelaxationTime", 0
    );
    UName_ = dict.lookupOrDefault<word>("U", "U");
    TName_ = dict.lookupOrDefault<word>("T", "T");
    pName_ = dict.lookupOrDefault<word>("p", "p");
    checkpointNames_ = dict.lookupOrDefault<wordList>
    (
        "checkpointFields",
        wordList({"U", "p_rgh", "T", "p", "rhok", "alphat", "phi"})
    );
    return true;
}


void Foam::functionObjects::tfsiCoupling::checkDdtSchemes() const
{
    for (const word& field : {UName_, TName_})
    {
        const word ddt("ddt(" + field + ")");
        const word scheme(mesh_.ddtScheme(ddt));
        if (scheme != "Euler" && scheme != "backward")
        {
            OStringStream msg;
            msg << "ddtSchemes: " << ddt << " is " << scheme << "; the"
                << " coupling rewinds a step with Euler or backward only"
                << " (their state is the fields' old time levels)";
            fail(msg.str());
        }
    }
}


void Foam::functionObjects::tfsiCoupling::widenByPrescribed
(
    scalar& lo,
    scalar& hi
) const
{
    const volScalarField& T = mesh_.lookupObject<volScalarField>(TName_);
    forAll(T.boundaryField(), patchi)
    {
        const fvPatchScalarField& Tb = T.boundaryField()[patchi];
        if (Tb.coupled())
        {
            continue;
        }
        if (isA<fixedValueFvPatchScalarField>(Tb))
        {
            forAll(Tb, i)
            {
                lo = min(lo, Tb[i]);
                hi = max(hi, Tb[i]);
            }
        }
        else if (isA<mixedFvPatchScalarField>(Tb))
        {
            // inletOutlet among them: the inlet value where water enters.
            const mixedFvPatchScalarField& m =
                refCast<const mixedFvPatchScalarField>(Tb);
            forAll(m, i)
            {
                if (m.valueFraction()[i] > 0)
                {
                    lo = min(lo, m.refValue()[i]);
                    hi = max(hi, m.refValue()[i]);
                }
            }
        }
    }
    reduce(lo, minOp<scalar>());
    reduce(hi, maxOp<scalar>());
}


bool Foam::functionObjects::tfsiCoupling::heatBalance
(
    FixedList<scalar, 4>& balance
) const
{
    // T's equation, kinematic, summed over the cells: the internal faces'
    // fluxes cancel, so the storage equals what the boundary faces let in
    // (conduction alphaEff |Sf| snGrad(T), advection phi T_b, the face values
    // the convection scheme's boundary coefficients give), the source and
    // the penalty, to the linear solver's tolerance. Advected heat is counted
    // from T_ref, phi (T_b - T_ref): the rest, -T_ref sum phi_b, is the heat
    // of the volume the flux makes inside (the overlap's dilatation, the
    // pressure solver's continuity error), which the conservative form makes
    // at 0 K; it is counted with the source. Times rho c, per unit depth.
    const tfsi::EnergyTerms& e = tfsi::EnergyTerms::get();
    const tfsi::PenaltyData& d = tfsi::PenaltyData::get();
    if (e.timeIndex != time_.timeIndex() || !(Cp_ > 0) || !d.ready)
    {
        return false;
    }
    const volScalarField& T = mesh_.lookupObject<volScalarField>(TName_);
    // The cases are one cell thick: per unit depth is per this thickness.
    const scalar depth = mesh_.bounds().span().z();
    const scalarField& V = mesh_.V().field();
    const scalarField& Tc = T.primitiveField();
    // The ddt scheme's own rate: (T - T_old)/dt with Euler, the backward
    // combination of three levels with backward.
    const scalarField rate(fvc::ddt(T)().primitiveField());

    const scalar Tref = referenceTemperature_;
    scalar stored = 0, boundary = 0, source = 0, exchanged = 0, made = 0;
    forAll(V, celli)
    {
        const scalar kept = e.heatStorage ? 1 : 1 - d.chi[celli];
        stored += kept*V[celli]*rate[celli];
        source += V[celli]*e.source[celli];
        // What the penalty takes, in the form the coordinator turns into the
        // solid's load: chi V (T - T_s)/eps.
        exchanged -=
            d.chi[celli]*V[celli]*(Tc[celli] - d.temperature[celli])
           /e.relaxationTime;
    }
    forAll(T.boundaryField(), patchi)
    {
        const fvPatchScalarField& Tb = T.boundaryField()[patchi];
        if (Tb.coupled() || Tb.empty())
        {
            continue;
        }
        const scalarField snGrad(Tb.snGrad());
        const scalarField& magSf = mesh_.magSf().boundaryField()[patchi];
        const scalarField& alpha = e.boundaryDiffusivity[patchi];
        const scalarField& phi = e.boundaryFlux[patchi];
        forAll(Tb, i)
        {
            boundary += alpha[i]*magSf[i]*snGrad[i] - phi[i]*(Tb[i] - Tref);
            made += phi[i];
        }
    }
    source -= Tref*made;
    reduce(stored, sumOp<scalar>());
    reduce(boundary, sumOp<scalar>());
    reduce(source, sumOp<scalar>());
    reduce(exchanged, sumOp<scalar>());
    const scalar scale = rho_*Cp_/depth;
    balance[0] = scale*stored;
    balance[1] = scale*boundary;
    balance[2] = scale*source;
    balance[3] = scale*exchanged;
    return true;
}


void Foam::functionObjects::tfsiCoupling::startBridge()
{
    if (mesh_.nSolutionD() != 2 || mesh_.geometricD()[vector::Z] != -1)
    {
        OStringStream msg;
        msg << "tfsiCoupling couples 2D cases only: one cell thick in z with"
            << " empty front and back patches (solution directions "
            << mesh_.solutionD() << ")";
        fail(msg.str());
    }

    // Each cell is represented by its face at the minimum z.
    const faceList& faces = mesh_.faces();
    const pointField& points = mesh_.points();
    const vectorField& Sf = mesh_.faceAreas();
    const vectorField& Cf = mesh_.faceCentres();
    const cellList& cellFaces = mesh_.cells();

    labelList pointMap(mesh_.nPoints(), -1);
    DynamicList<point> localPoints;
    labelList offsets(mesh_.nCells() + 1, 0);
    DynamicList<label> nodes;
    forAll(cellFaces, celli)
    {
        label bottom = -1;
        scalar zMin = GREAT;
        for (const label facei : cellFaces[celli])
        {
            const vector& s = Sf[facei];
            if (mag(s.z()) > 0.5*mag(s) && Cf[facei].z() < zMin)
            {
                zMin = Cf[facei].z();
                bottom = facei;
            }
        }
        if (bottom < 0)
        {
            OStringStream msg;
        msg << "cell " << celli << " has no face normal to z";
        fail(msg.str());
        }
        face f(faces[bottom]);
        if (Sf[bottom].z() < 0)
        {
            f.flip();
        }
        offsets[celli] = nodes.size();
        for (const label pointi : f)
        {
            if (pointMap[pointi] < 0)
            {
                pointMap[pointi] = localPoints.size();
                localPoints.append(points[pointi]);
            }
            nodes.append(pointMap[pointi]);
        }
    }
    offsets[mesh_.nCells()] = nodes.size();

    List<pointField> allPoints(Pstream::nProcs());
    List<labelList> allOffsets(Pstream::nProcs());
    List<labelList> allNodes(Pstream::nProcs());
    allPoints[Pstream::myProcNo()] = localPoints;
    allOffsets[Pstream::myProcNo()] = offsets;
    allNodes[Pstream::myProcNo()] = nodes;
    Pstream::gatherList(allPoints);
    Pstream::gatherList(allOffsets);
    Pstream::gatherList(allNodes);

    string error;
    if (Pstream::master())
    {
        std::vector<double> xy;
        std::vector<uint64_t> flatOffsets(1, 0);
        std::vector<uint64_t> flatNodes;
        forAll(allPoints, proci)
        {
            const uint64_t pointBase = xy.size()/2;
            for (const point& p : allPoints[proci])
            {
                xy.push_back(p.x());
                xy.push_back(p.y());
            }
            const labelList& o = allOffsets[proci];
            for (label c = 0; c + 1 < o.size(); ++c)
            {
                for (label k = o[c]; k < o[c + 1]; ++k)
                {
                    flatNodes.push_back(pointBase + allNodes[proci][k]);
                }
                flatOffsets.push_back(flatNodes.size());
            }
        }
        char message[messageSize];
        if
        (
            tfsi_bridge_start
            (
                xy.size()/2, xy.data(),
                flatOffsets.size() - 1, flatOffsets.data(), flatNodes.data(),
                message, messageSize
            ) != 0
        )
        {
            error = message;
        }
        else
        {
            Info<< "tfsiCoupling: serving " << cells_.size() << " cells ("
                << Pstream::nProcs() << " rank(s)) to the coordinator" << endl;
        }
    }
    Pstream::scatter(error);
    if (!error.empty())
    {
        OStringStream msg;
        msg << "cannot start the coupling bridge: " << error.c_str();
        fail(msg.str());
    }
}


void Foam::functionObjects::tfsiCoupling::gatherFields
(
    std::vector<double>& velocity,
    List<scalar>& T,
    List<scalar>& p
) const
{
    const volVectorField& U = mesh_.lookupObject<volVectorField>(UName_);
    const volScalarField& Tf = mesh_.lookupObject<volScalarField>(TName_);
    const volScalarField& pk = mesh_.lookupObject<volScalarField>(pName_);
    List<scalar> ux, uy;
    cells_.gather(scalarField(U.primitiveField().component(vector::X)), ux);
    cells_.gather(scalarField(U.primitiveField().component(vector::Y)), uy);
    cells_.gather(Tf.primitiveField(), T);
    // Kinematic pressure (p/rho) to Pa.
    cells_.gather(scalarField(rho_*pk.primitiveField()), p);
    velocity.assign(2*ux.size(), 0.0);
    forAll(ux, i)
    {
        velocity[2*i] = ux[i];
        velocity[2*i + 1] = uy[i];
    }
}


void Foam::functionObjects::tfsiCoupling::startOutput()
{
    std::vector<double> velocity;
    List<scalar> allT, allP;
    gatherFields(velocity, allT, allP);

    // The VTU series follows the case's writeInterval (timeStep control:
    // the coordinator's [run] write_every).
    const label writeEvery = time_.controlDict().lookupOrDefault<label>
    (
        "writeInterval", 1
    );
    string error;
    if (Pstream::master())
    {
        const label n = cells_.size();
        char message[messageSize];
        const int started = tfsi_bridge_start_output
        (
            n, velocity.data(), allT.cdata(), allP.cdata(), time_.value(),
            writeEvery > 0 ? uint64_t(writeEvery) : 0, rho_, Cp_,
            penaltyRelaxationTime_, message, messageSize
        );
        if (started < 0)
        {
            error = message;
        }
        else if (started == 1)
        {
            Info<< "tfsiCoupling: writing fluid.pvd every " << writeEvery
                << " committed step(s)" << endl;
        }
    }
    Pstream::scatter(error);
    if (!error.empty())
    {
        OStringStream msg;
        msg << "cannot start the fluid output: " << error.c_str();
        fail(msg.str());
    }
}


void Foam::functionObjects::tfsiCoupling::saveCheckpoint()
{
    if (scalarStates_.empty() && vectorStates_.empty() && fluxStates_.empty())
    {
        for (const word& n : checkpointNames_)
        {
            if (mesh_.foundObject<volScalarField>(n))
            {
                scalarStates_.append(new FieldState<volScalarField>(n));
            }
            else if (mesh_.foundObject<volVectorField>(n))
            {
                vectorStates_.append(new FieldState<volVectorField>(n));
            }
            else if (mesh_.foundObject<surfaceScalarField>(n))
            {
                fluxStates_.append(new FieldState<surfaceScalarField>(n));
            }
            else
            {
                Info<< "tfsiCoupling: no field " << n << " to checkpoint"
                    << endl;
            }
        }
    }
    for (FieldState<volScalarField>& s : scalarStates_)
    {
        s.save(mesh_.lookupObject<volScalarField>(s.name()));
    }
    for (FieldState<volVectorField>& s : vectorStates_)
    {
        s.save(mesh_.lookupObject<volVectorField>(s.name()));
    }
    for (FieldState<surfaceScalarField>& s : fluxStates_)
    {
        s.save(mesh_.lookupObject<surfaceScalarField>(s.name()));
    }
    checkpointTime_ = time_.value();
    checkpointIndex_ = time_.timeIndex();
    checkpointTimeState_ = time_;
}


void Foam::functionObjects::tfsiCoupling::restoreCheckpoint()
{
    // Time first: assigning a field then sees a new time index and moves
    // its values to old time, which the saved old time then overwrites.
    // The whole TimeState: the next ++runTime makes deltaT0 the committed
    // step's dt from deltaTSave (a bare setTime would leave there the dt of
    // the attempt being discarded).
    static_cast<TimeState&>(time()) = checkpointTimeState_;
    time().setTime(checkpointTime_, checkpointIndex_);
    for (const FieldState<volScalarField>& s : scalarStates_)
    {
        s.restore(mesh_.lookupObjectRef<volScalarField>(s.name()));
    }
    for (const FieldState<volVectorField>& s : vectorStates_)
    {
        s.restore(mesh_.lookupObjectRef<volVectorField>(s.name()));
    }
    for (const FieldState<surfaceScalarField>& s : fluxStates_)
    {
        s.restore(mesh_.lookupObjectRef<surfaceScalarField>(s.name()));
    }
}


void Foam::functionObjects::tfsiCoupling::replyOk()
{
    if (Pstream::master())
    {
        char message[messageSize];
        if (tfsi_bridge_reply_ok(message, messageSize) != 0)
        {
            OStringStream msg;
        msg << "cannot answer the coordinator: " << message;
        fail(msg.str());
        }
    }
}


void Foam::functionObjects::tfsiCoupling::replyFailed(const string& problem)
{
    Info<< "tfsiCoupling: refusing the request: " << problem.c_str() << endl;
    if (Pstream::master())
    {
        char message[messageSize];
        if (tfsi_bridge_reply_failed(problem.c_str(), message, messageSize) != 0)
        {
            OStringStream msg;
        msg << "cannot answer the coordinator: " << message;
        fail(msg.str());
        }
    }
}


void Foam::functionObjects::tfsiCoupling::replyAdvance(double solveSeconds)
{
    const clock::time_point t0 = clock::now();
    std::vector<double> velocity;
    List<scalar> allT, allP;
    gatherFields(velocity, allT, allP);

    FixedList<scalar, 4> balance(Zero);
    const bool balanced = heatBalance(balance);
    if (!balanced && !noBalanceLogged_)
    {
        Info<< "tfsiCoupling: the answers carry no heat balance: "
            << (
                   Cp_ > 0
                 ? "T's equation had no tfsiPenalty fvOption (or names no"
                   " phi and alphaEff, as buoyantBoussinesqPimpleFoam does)"
                 : "Cp is not set in the tfsiCoupling entry"
               )
            << endl;
        noBalanceLogged_ = true;
    }
    stepLowest_ = committedLowest_;
    stepHighest_ = committedHighest_;
    widenByPrescribed(stepLowest_, stepHighest_);
    const double bounds[2] = {stepLowest_, stepHighest_};

    if (Pstream::master())
    {
        const label n = cells_.size();
        char message[messageSize];
        if
        (
            tfsi_bridge_reply_advance
            (
                n, velocity.data(), allT.cdata(), allP.cdata(),
                balanced ? balance.cdata() : nullptr, bounds, solveSeconds,
                adapterSeconds_ + secondsSince(t0), message, messageSize
            ) != 0
        )
        {
            OStringStream msg;
        msg << "cannot answer the coordinator: " << message;
        fail(msg.str());
        }
    }
}


bool Foam::functionObjects::tfsiCoupling::serve()
{
    const label nLocal = mesh_.nCells();
    const label nAll = cells_.size();
    while (true)
    {
        List<scalar> header(6, Zero);
        string error;
        List<scalar> allChi, allUx, allUy, allT, allFraction;
        if (Pstream::master())
        {
            List<scalar> chi(nAll), u(2*nAll), T(nAll), fraction(nAll);
            TfsiRequest req = {0, 0, 0, 0, 0, 0};
            char message[messageSize];
            const int kind = tfsi_bridge_wait
            (
                &req, nAll, chi.data(), u.data(), T.data(), fraction.data(),
                message, messageSize
            );
            header[0] = kind;
            header[1] = req.iteration;
            header[2] = req.step;
            header[3] = req.t;
            header[4] = req.dt;
            header[5] = req.reference_temperature;
            if (kind == TFSI_ERROR)
            {
                error = message;
            }
            else if (kind == TFSI_ADVANCE)
            {
                allChi.transfer(chi);
                allT.transfer(T);
                allFraction.transfer(fraction);
                allUx.setSize(nAll);
                allUy.setSize(nAll);
                for (label i = 0; i < nAll; ++i)
                {
                    allUx[i] = u[2*i];
                    allUy[i] = u[2*i + 1];
                }
            }
        }
        Pstream::scatter(header);
        Pstream::scatter(error);
        const clock::time_point t0 = clock::now();
        const int kind = int(header[0]);
        const uint64_t step = uint64_t(header[2]);
        const scalar t = header[3];
        // An advance's times are judged against its own dt, a commit's
        // against the advanced step's.
        const scalar dt = kind == TFSI_ADVANCE ? header[4] : stepDt_;
        const scalar tTolerance = 1e-6*dt + 1e-12*mag(t);

        if (kind == TFSI_ERROR)
        {
            OStringStream msg;
        msg << "the coupling session ended: " << error.c_str();
        fail(msg.str());
        }
        else if (kind == TFSI_ADVANCE)
        {
            OStringStream problem;
            if (!(dt > 0 && dt < GREAT))
            {
                problem << "advance of step " << label(step)
                    << " with dt = " << dt << " s; dt must be positive"
                    << " and finite";
            }
            else if (solving_ && step != step_)
            {
                problem << "advance of step " << label(step)
                    << " while step " << label(step_)
                    << " is not committed";
            }
            else if (mag(t - checkpointTime_) > tTolerance)
            {
                problem << "advance of step " << label(step) << " from t = "
                    << t << " s, but OpenFOAM's checkpoint is at t = "
                    << checkpointTime_ << " s";
            }
            if (!problem.str().empty())
            {
                replyFailed(problem.str());
                continue;
            }
            if (solving_)
            {
                restoreCheckpoint();
            }
            // Before ++runTime: the step's size, whatever the case's deltaT
            // or the last attempt's.
            time().setDeltaT(dt, false);
            solving_ = true;
            step_ = step;
            stepDt_ = dt;
            referenceTemperature_ = header[5];

            scalarField chi(nLocal), ux(nLocal), uy(nLocal), T(nLocal);
            scalarField fraction(nLocal);
            cells_.scatter(allChi, chi);
            cells_.scatter(allUx, ux);
            cells_.scatter(allUy, uy);
            cells_.scatter(allT, T);
            cells_.scatter(allFraction, fraction);
            tfsi::PenaltyData& d = tfsi::PenaltyData::get();
            d.chi.transfer(chi);
            d.velocity.setSize(nLocal);
            forAll(d.velocity, i)
            {
                d.velocity[i] = vector(ux[i], uy[i], 0);
            }
            d.temperature.transfer(T);
            d.ready = true;
            solidFraction_->primitiveFieldRef() = fraction;
            solidFraction_->correctBoundaryConditions();

            adapterSeconds_ = secondsSince(t0);
            solveStart_ = clock::now();
            return true;
        }
        else if (kind == TFSI_COMMIT)
        {
            OStringStream problem;
            if (!solving_ || step != step_)
            {
                problem << "commit of step " << label(step)
                    << " that was not advanced";
            }
            else if (mag(t - time_.value()) > tTolerance)
            {
                problem << "commit of step " << label(step) << " at t = " << t
                    << " s, but the step ends at t = " << time_.value()
                    << " s";
            }
            if (!problem.str().empty())
            {
                replyFailed(problem.str());
                continue;
            }
            // The coordinator's clock (t_n + dt to round-off): the next
            // step starts where it says.
            time().setTime(t, time_.timeIndex());
            saveCheckpoint();
            committedLowest_ = stepLowest_;
            committedHighest_ = stepHighest_;
            solving_ = false;
            ++stepsCommitted_;
            replyOk();
        }
        else if (kind == TFSI_FINISH)
        {
            if (solving_)
            {
                // The last advance was not accepted: end on the committed state.
                restoreCheckpoint();
                solving_ = false;
            }
            if (stepsCommitted_ > 0)
            {
                time().writeNow();
            }
            time().setEndTime(time_.value());
            ended_ = true;
            Info<< "tfsiCoupling: finished after " << stepsCommitted_
                << " committed step(s) at t = " << time_.value() << endl;
            replyOk();
            if (Pstream::master())
            {
                char message[messageSize];
                if (tfsi_bridge_join(message, messageSize) != 0)
                {
                    WarningInFunction
                        << "closing the coupling session: " << message << endl;
                }
            }
            return false;
        }
        else
        {
            OStringStream msg;
        msg << "unknown request kind " << kind;
        fail(msg.str());
        }
    }
}


bool Foam::functionObjects::tfsiCoupling::execute()
{
    if (ended_)
    {
        return true;
    }
    if (!solving_)
    {
        OStringStream msg;
        msg << "OpenFOAM took a time step the coordinator did not ask for";
        fail(msg.str());
    }
    replyAdvance(secondsSince(solveStart_));
    serve();
    return true;
}


bool Foam::functionObjects::tfsiCoupling::write()
{
    return true;
}


bool Foam::functionObjects::tfsiCoupling::end()
{
    return true;
}
