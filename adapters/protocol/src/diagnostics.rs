//! Optional per-advance outputs with which a participant reports its own
//! heat balance and the temperature bounds of its data, so that the
//! coordinator can check the coupled step's energy and its maximum
//! principle. Both travel as one-dof [`FieldData`] with the components
//! below; a participant that does not send them is simply not checked.

use crate::FieldData;

/// Name of the heat-balance field.
pub const HEAT_BALANCE: &str = "heat_balance";

/// Components of [`HEAT_BALANCE`], all heat rates over the step (W, W/m per
/// unit depth in 2D), as the participant's discretisation counts them:
///
/// - `stored`: the rate of change of the heat the participant stores (its
///   time scheme's storage term, summed over its domain);
/// - `boundary`: heat entering through its own boundaries (conduction at
///   prescribed temperatures and heat fluxes, and advection);
/// - `source`: heat made inside (viscous dissipation, thermo-elastic
///   heating) or carried by volume the overlap's continuity creates;
/// - `exchanged`: heat the participant receives from the other through
///   the coupling (the fluid's is negative: what it gives the solid).
///
/// A conservative participant has stored = boundary + source + exchanged.
pub const HEAT_BALANCE_TERMS: [&str; 4] = ["stored", "boundary", "source", "exchanged"];

/// The temperature (K) a fluid's heat balance counts advected heat from,
/// sent with every advance (one value): volume a not exactly solenoidal
/// velocity makes or removes (a dilating solid's, Taylor-Hood's) carries
/// rho c (T - T_ref), so that a uniform temperature at T_ref moves no heat
/// whatever the velocity does. The coordinator sends the solid's initial
/// mean temperature; without it a fluid counts from 0 K.
pub const REFERENCE_TEMPERATURE: &str = "reference_temperature";

/// Name of the field with the bounds of a participant's temperature data:
/// [lowest, highest] over its initial field and every prescribed boundary
/// temperature so far (K). Where no heat is made inside and no heat flux is
/// prescribed, the maximum principle keeps every temperature between them.
pub const TEMPERATURE_BOUNDS: &str = "temperature_bounds";

/// The cut-cell heat exchange's fields (`[fluid.overlap] heat_exchange =
/// "interface"`), sent to the fluid on the coupling mesh it registered:
/// per coupling cell 0 (no solid), 1 (partly covered) or 2 (covered whole),
/// sent with the two below whenever the solid's configuration changes.
pub const CUT_COVERED: &str = "cut_covered";
/// [coupling cell, x, y, weight (m^2)] per quadrature point over the covered
/// part of the partly covered cells.
pub const CUT_OVERLAP: &str = "cut_overlap";
/// [coupling cell, x, y, weight (m), n_x, n_y] per quadrature point of the
/// solid's wetted boundary, n its outward normal.
pub const INTERFACE_POINTS: &str = "interface_points";
/// The solid's temperature at each interface point (K), every iteration.
pub const INTERFACE_TEMPERATURE: &str = "interface_temperature";
/// The fluid's reply: heat flux into the solid at each interface point
/// (W/m^2).
pub const INTERFACE_HEAT_FLUX: &str = "interface_heat_flux";

/// A participant's heat balance over one step (W, or W/m in 2D).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct HeatBalance {
    pub stored: f64,
    pub boundary: f64,
    pub source: f64,
    pub exchanged: f64,
}

impl HeatBalance {
    pub fn to_field(self) -> FieldData {
        FieldData::new(
            HEAT_BALANCE,
            HEAT_BALANCE_TERMS.len(),
            vec![self.stored, self.boundary, self.source, self.exchanged],
        )
    }

    /// The balance in `fields`, if the participant sent one.
    pub fn from_fields(fields: &[FieldData]) -> Option<HeatBalance> {
        let f = fields.iter().find(|f| f.name == HEAT_BALANCE)?;
        match f.values[..] {
            [stored, boundary, source, exchanged] => Some(HeatBalance {
                stored,
                boundary,
                source,
                exchanged,
            }),
            _ => None,
        }
    }

    /// stored − (boundary + source + exchanged): what the participant's own
    /// discretisation fails to conserve.
    pub fn imbalance(&self) -> f64 {
        self.stored - (self.boundary + self.source + self.exchanged)
    }
}

/// [lowest, highest] temperature data of a participant.
pub fn bounds_field(lowest: f64, highest: f64) -> FieldData {
    FieldData::new(TEMPERATURE_BOUNDS, 2, vec![lowest, highest])
}

/// The bounds in `fields`, if sent.
pub fn bounds_from_fields(fields: &[FieldData]) -> Option<(f64, f64)> {
    let f = fields.iter().find(|f| f.name == TEMPERATURE_BOUNDS)?;
    match f.values[..] {
        [lo, hi] => Some((lo, hi)),
        _ => None,
    }
}
