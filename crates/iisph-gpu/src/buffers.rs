//! Every GPU array of the solver, declared once: one [`Buffers`] field each, named as in
//! the WGSL and, where the CPU has the same quantity, as in iisph-core's `Fluid`. The same
//! declaration, as data ([`ARRAYS`]), sizes the allocation, the memory estimate made
//! before anything is allocated, and the type each pass-table binding is checked against.

use crate::layout::{
    sort_counts_words, CameraUniform, GpuParams, RangeParams, ScanParams, SolveStats, SortParams, SplatParams, WaterUniform, MOVING_HEADER,
    WORKGROUP_SIZE,
};
use crate::GpuContext;
use iisph_core::grid::GridGeometry;

/// What one element of an array is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Elem {
    /// `vec4<f32>`: a position or vector (w: a mark or unused), 16 bytes.
    Vec4,
    /// A packed vector, three `f32` words (`array<Packed3>`, common.wgsl), 12 bytes.
    Vec3,
    /// `f32`.
    F32,
    /// `u32` (or `atomic<u32>`).
    U32,
    /// The per-step `Params` ([`GpuParams`]), a read-only storage buffer (common.wgsl).
    Params,
    /// `SolveStats` ([`SolveStats`]; the particle passes bind it as `array<atomic<u32>>`).
    Stats,
    /// The radix sort's uniform `SortParams`.
    SortParams,
    /// The prefix scan's uniform `ScanParams`.
    ScanParams,
    /// The cell ranges' uniform `RangeParams`.
    RangeParams,
    /// The renderer's uniform `Camera` ([`CameraUniform`], billboard.wgsl).
    Camera,
    /// The water splat's uniform `SplatParams`.
    SplatParams,
    /// The water style's uniform `Water` ([`WaterUniform`], billboard.wgsl).
    Water,
    /// Not an array: a `texture_depth_2d` (the renderer's depth buffer).
    DepthTexture,
    /// Not an array: a `texture_2d<f32>` read with textureLoad (an RGBA8 image).
    Texture,
    /// Not an array: a `texture_storage_2d<rgba8unorm, write>`.
    StorageTexture,
}

impl Elem {
    pub const fn bytes(self) -> u64 {
        match self {
            Elem::Vec4 => 16,
            Elem::Vec3 => 12,
            Elem::F32 | Elem::U32 => 4,
            Elem::Params => std::mem::size_of::<GpuParams>() as u64,
            Elem::Stats => std::mem::size_of::<SolveStats>() as u64,
            Elem::SortParams => std::mem::size_of::<SortParams>() as u64,
            Elem::ScanParams => std::mem::size_of::<ScanParams>() as u64,
            Elem::RangeParams => std::mem::size_of::<RangeParams>() as u64,
            Elem::Camera => std::mem::size_of::<CameraUniform>() as u64,
            Elem::SplatParams => std::mem::size_of::<SplatParams>() as u64,
            Elem::Water => std::mem::size_of::<WaterUniform>() as u64,
            // Textures have no size to check.
            Elem::DepthTexture | Elem::Texture | Elem::StorageTexture => 0,
        }
    }
}

/// How many elements an array has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Len {
    /// One per fluid particle.
    Fluid,
    /// One per boundary particle.
    Boundary,
    /// One per boundary particle where the boundary has pressures of its own
    /// (`solver.boundary_pressure = "extrapolated"`), else none.
    OwnBoundary,
    /// One per grid cell key.
    Keys,
    /// One per moving boundary particle (`[obstacle.motion]`).
    Moving,
    /// Two per moving boundary particle where rigid bodies are among them, else none.
    BodyForces,
    /// The `moving` header ([`MOVING_HEADER`] words) and one key per moving particle.
    MovingWords,
    /// The staging of a step's placement: a position (4 words), a friction and a `moving`
    /// word per moving particle, and the header.
    MovingStage,
    /// The grid's per-axis key tables (dims.x + dims.y + dims.z).
    Spread,
    /// One per workgroup of a pass over the fluid.
    PerWorkgroup,
    /// One per fluid particle, rounded up to whole workgroups.
    FluidWorkgroups,
    /// The radix sort's digit counts for the fluid: a word per digit per block.
    SortCounts,
    /// A fixed count.
    Fixed(u64),
}

/// The sizes the arrays are made for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Counts {
    pub fluid: u64,
    pub boundary: u64,
    /// Moving boundary particles (the last `moving` of `boundary`).
    pub moving: u64,
    /// Their force records where rigid bodies are among them (2 per particle), else 0.
    pub body_forces: u64,
    /// Boundary particles with a pressure of their own: all of them or none.
    pub own_boundary: u64,
    pub keys: u64,
    pub spread: u64,
}

impl Counts {
    /// The counts of a scene with `fluid` and `boundary` particles on `grid`, its boundary
    /// with pressures of its own where `own_pressure`.
    pub fn new(fluid: usize, boundary: usize, own_pressure: bool, grid: &GridGeometry) -> Self {
        Self {
            fluid: fluid as u64,
            boundary: boundary as u64,
            moving: 0,
            body_forces: 0,
            own_boundary: if own_pressure { boundary as u64 } else { 0 },
            keys: grid.key_count as u64,
            spread: grid.dims.iter().sum::<u32>() as u64,
        }
    }
}

/// One declared array.
#[derive(Clone, Copy, Debug)]
pub struct Array {
    pub name: &'static str,
    pub elem: Elem,
    pub len: Len,
    /// Usages beyond storage and copies (VERTEX: the renderer draws it; INDIRECT).
    pub usage: wgpu::BufferUsages,
    /// The array whose buffer this one shares (their lives do not overlap), if any.
    pub alias_of: Option<&'static str>,
}

impl Array {
    pub fn elements(&self, c: &Counts) -> u64 {
        match self.len {
            Len::Fluid => c.fluid,
            Len::Boundary => c.boundary,
            Len::OwnBoundary => c.own_boundary,
            Len::Keys => c.keys,
            Len::Moving => c.moving,
            Len::BodyForces => c.body_forces,
            Len::MovingWords => MOVING_HEADER as u64 + c.moving,
            Len::MovingStage => MOVING_HEADER as u64 + 6 * c.moving,
            Len::Spread => c.spread,
            Len::PerWorkgroup => c.fluid.div_ceil(WORKGROUP_SIZE as u64),
            Len::FluidWorkgroups => c.fluid.div_ceil(WORKGROUP_SIZE as u64) * WORKGROUP_SIZE as u64,
            Len::SortCounts => sort_counts_words(c.fluid as u32),
            Len::Fixed(k) => k,
        }
    }

    /// Bytes the array needs (at least one element: an empty binding is not allowed).
    pub fn bytes(&self, c: &Counts) -> u64 {
        self.elements(c).max(1) * self.elem.bytes()
    }

    /// Bytes it allocates: none for an alias.
    pub fn allocated(&self, c: &Counts) -> u64 {
        if self.alias_of.is_some() {
            0
        } else {
            self.bytes(c)
        }
    }

    fn create(&self, ctx: &GpuContext, c: &Counts) -> wgpu::Buffer {
        use wgpu::BufferUsages as U;
        let base = U::STORAGE | U::COPY_SRC | U::COPY_DST;
        ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(self.name),
            size: self.bytes(c),
            usage: base | self.usage,
            mapped_at_creation: false,
        })
    }
}

/// The declared array called `name`.
pub fn array(name: &str) -> &'static Array {
    ARRAYS.iter().find(|a| a.name == name).unwrap_or_else(|| panic!("no GPU array `{name}`"))
}

/// What is wrong with the aliases among `arrays` for `counts`, one line each (empty:
/// nothing): an alias of no declared array, of an alias, or larger than its owner.
/// `Buffers::new` refuses to build on any, so a resized array cannot leave an alias
/// writing past its owner's end.
pub fn alias_problems(arrays: &[Array], counts: &Counts) -> Vec<String> {
    let mut out = Vec::new();
    for a in arrays {
        let Some(owner) = a.alias_of else { continue };
        match arrays.iter().find(|o| o.name == owner) {
            None => out.push(format!("`{}` is an alias of `{owner}`, which is not declared", a.name)),
            Some(o) if o.alias_of.is_some() => out.push(format!("`{}` is an alias of `{owner}`, itself an alias", a.name)),
            Some(o) if a.bytes(counts) > o.bytes(counts) => out.push(format!(
                "`{}` ({} bytes for {counts:?}) does not fit in `{owner}`'s buffer ({} bytes)",
                a.name,
                a.bytes(counts),
                o.bytes(counts)
            )),
            Some(_) => {}
        }
    }
    out
}

/// Total bytes the declared arrays allocate for `counts` (the sort's scan sums are apart:
/// `RadixSort::scan_bytes`).
pub fn declared_bytes(counts: &Counts) -> u64 {
    ARRAYS.iter().map(|a| a.allocated(counts)).sum()
}

macro_rules! alias {
    () => {
        None
    };
    ($owner:ident) => {
        Some(stringify!($owner))
    };
}

macro_rules! arrays {
    ($( $(#[doc = $doc:literal])* $name:ident: [$elem:ident; $len:expr] $(+ $usage:ident)? $(= $alias:ident)?; )+) => {
        /// The solver's GPU arrays (see the module doc).
        pub(crate) struct Buffers { $( $(#[doc = $doc])* pub $name: wgpu::Buffer, )+ }

        /// The solver's GPU arrays as data (one `Buffers` field each), in declaration order.
        pub const ARRAYS: &[Array] = &[$(
            Array {
                name: stringify!($name),
                elem: Elem::$elem,
                len: { #[allow(unused_imports)] use Len::*; $len },
                usage: wgpu::BufferUsages::empty() $(.union(wgpu::BufferUsages::$usage))?,
                alias_of: alias!($($alias)?),
            },
        )+];

        impl Buffers {
            /// Every array, zeroed, sized for `counts`.
            pub(crate) fn new(ctx: &GpuContext, counts: &Counts) -> Self {
                let problems = alias_problems(ARRAYS, counts);
                assert!(problems.is_empty(), "{}", problems.join("; "));
                // Every array that is no alias, then the aliases as clones of their buffer.
                let own: Vec<(&str, wgpu::Buffer)> =
                    ARRAYS.iter().filter(|a| a.alias_of.is_none()).map(|a| (a.name, a.create(ctx, counts))).collect();
                let buffer = |name: &str| {
                    let target = array(name).alias_of.unwrap_or(name);
                    own.iter().find(|(n, _)| *n == target).map(|(_, b)| b.clone()).unwrap()
                };
                Self { $( $name: buffer(stringify!($name)), )+ }
            }

            /// The buffer of array `name`.
            pub(crate) fn by_name(&self, name: &str) -> &wgpu::Buffer {
                match name {
                    $( stringify!($name) => &self.$name, )+
                    _ => panic!("no GPU array `{name}`"),
                }
            }

            /// Array `name` read back whole as `counts` sizes it (its elements times its
            /// element's words), as 32-bit words.
            pub(crate) fn read(&self, ctx: &GpuContext, name: &str, counts: &Counts) -> Result<Vec<u32>, crate::Error> {
                let bytes = array(name).elements(counts) * array(name).elem.bytes();
                if bytes == 0 {
                    return Ok(Vec::new());
                }
                Ok(bytemuck::cast_slice(&ctx.read_buffer(self.by_name(name), bytes)?).to_vec())
            }

            /// Bytes allocated (an alias's buffer counted once, under its owner).
            pub(crate) fn bytes(&self) -> u64 {
                0 $( + if array(stringify!($name)).alias_of.is_some() { 0 } else { self.$name.size() } )+
            }
        }
    };
}

arrays! {
    /// What every pass reads (`GpuParams`; dt is the step being taken): storage, not
    /// uniform, since it changes every step (common.wgsl says why).
    params: [Params; Fixed(1)];
    /// The grid's per-axis key tables (`spread_table`).
    spread: [U32; Spread];
    /// Fluid positions, key-sorted; w marks the particles outside the grid (common.wgsl
    /// FLYING, LOST). Drawn by the renderer, as are v and p.
    x: [Vec4; Fluid] + VERTEX;
    /// Fluid velocities, key-sorted.
    v: [Vec3; Fluid] + VERTEX;
    /// Pressures, Pa; kept between steps for the warm start.
    p: [F32; Fluid] + VERTEX;
    /// Each particle's index in the scene's order.
    id: [U32; Fluid];
    /// Densities, kg/m^3 (0 outside the grid). Drawn by the water style (its spray).
    rho: [F32; Fluid] + VERTEX;
    /// The displacement factor d_ii.
    d_ii: [Vec3; Fluid];
    /// t_i = sum_j d_ij p_j + d_ii p_i (compute_sum_dij_pj; the CPU keeps sum_j d_ij p_j).
    /// Dead from integrate to the next loop: the sort's digit counts then (whole
    /// workgroups, so that they fit).
    t: [Vec3; FluidWorkgroups];
    /// Density under the non-pressure forces. Dead from integrate to the next compute_aii:
    /// the sort's ping-pong keys then.
    rho_adv: [F32; Fluid];
    /// The diagonal a_ii. Dead like rho_adv: the sort's ping-pong values.
    a_ii: [F32; Fluid];
    /// The radix sort's ping-pong keys, values and digit counts (`RadixSort::with_buffers`),
    /// in the buffers of arrays dead while it runs.
    sort_keys: [U32; Fluid] = rho_adv;
    sort_values: [U32; Fluid] = a_ii;
    sort_counts: [U32; SortCounts] = t;
    /// The next Jacobi pressure during the loop; the unsorted copy of p during the
    /// neighbour search's gather.
    p_next: [F32; Fluid];
    /// The new positions (integrate), unsorted until the neighbour search gathers them. In
    /// d_ii's buffer: d_ii lives from predict_advection to the end of the pressure loop,
    /// x_new from integrate to the gather.
    x_new: [Vec3; Fluid] = d_ii;
    /// The new velocity: v_adv from predict_advection until integrate turns it into v'
    /// (no particle reads another's), then gathered like x_new.
    v_new: [Vec3; Fluid];
    /// The unsorted copy of id the gather reads.
    id_unsorted: [U32; Fluid];
    /// Sort keys (`iisph_core::sim::sort_key`) and, after the sort, in key order.
    keys: [U32; Fluid];
    /// The particle index of each key: the gather's source. In rho's buffer: rho is dead
    /// from integrate (its last reader) to compute_density, which follows the gather.
    values: [U32; Fluid] = rho;
    /// Start and end of each cell's fluid particles in the sorted order.
    fluid_start: [U32; Keys];
    fluid_end: [U32; Keys];
    /// Boundary positions with psi_b = rho0 V_b in w, key-sorted once.
    boundary: [Vec4; Boundary] + VERTEX;
    /// nu_b, each boundary particle's wall friction (m^2/s), in the boundary's order.
    boundary_friction: [F32; Boundary];
    boundary_start: [U32; Keys];
    boundary_end: [U32; Keys];
    /// The moving boundary particles (the last of `boundary`, re-sorted each step): a
    /// header ([`MOVING_HEADER`]: count 0 where nothing moves) and their cell keys in
    /// order, which the walk searches (neighbours.wgsl `walk_moving`).
    moving: [U32; MovingWords];
    /// Their velocities over the step, m/s (xyz; in `moving`'s order).
    boundary_v: [Vec4; Moving];
    /// Rigid bodies: the fluid's pressure and friction force on each moving particle
    /// (moving_forces), read back each step; one element without bodies.
    moving_force: [Vec4; BodyForces];
    /// The next placement, written before the step and copied into `boundary`,
    /// `boundary_friction` and `moving` after integrate (positions, frictions, then the
    /// `moving` words).
    moving_stage: [U32; MovingStage];
    /// An extrapolated boundary's pressures p_b, Pa (extrapolate_boundary), in the
    /// boundary's order; one word for a mirrored boundary.
    boundary_p: [F32; OwnBoundary];
    /// compute_pressure's per-workgroup residual sums.
    residual_partials: [F32; PerWorkgroup];
    /// compute_density's per-workgroup (sum, max, active count, unused).
    density_partials: [Vec4; PerWorkgroup];
    /// The loop's control and the step's statistics, read by the CPU.
    stats: [Stats; Fixed(1)];
    /// The pressure loop's indirect dispatch arguments (x, y, z).
    args: [U32; Fixed(3)] + INDIRECT;
    /// The last accepted state (x, v, p, id as the step left them), which a rejected step
    /// goes back to (iisph_core::timestep); copied at the start of the step after it.
    x_good: [Vec4; Fluid];
    v_good: [Vec3; Fluid];
    p_good: [F32; Fluid];
    id_good: [U32; Fluid];
}
