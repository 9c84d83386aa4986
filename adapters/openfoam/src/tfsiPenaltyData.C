#include "tfsiPenaltyData.H"

Foam::tfsi::PenaltyData& Foam::tfsi::PenaltyData::get()
{
    static PenaltyData data;
    return data;
}


Foam::tfsi::EnergyTerms& Foam::tfsi::EnergyTerms::get()
{
    static EnergyTerms terms;
    return terms;
}
