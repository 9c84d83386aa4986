#include "tfsiPenaltyData.H"

Foam::tfsi::PenaltyData& Foam::tfsi::PenaltyData::get()
{
    static PenaltyData data;
    return data;
}
