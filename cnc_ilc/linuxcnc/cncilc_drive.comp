component cncilc_drive "cncilc's servo axis for LinuxCNC: the position loop of cncilc's cascade controller and the axis plant of cnc_ilc.servo.plant, stepped as cncilc's simulator steps them";
description """Per servo period: v_cmd = kv (r - x_enc) + kff (r - r_prev) / T; then nsub sub-steps of
a PI velocity loop with a current limit (conditional integration), the mass with viscous and LuGre
friction and a repeating position-dependent disturbance, by semi-implicit Euler with the exact
bristle update (cnc_ilc/servo/plant.py, advance_axis). Written by cncilc linuxcnc config; the
sim.noise of cncilc's config is not modelled (LinuxCNC's runs repeat sample for sample).""";
pin in float pos_cmd "position command, joint units (mm or deg)";
pin out float pos_fb "load encoder position, joint units";
pin out float vel "velocity, joint units per second";
pin out bit saturated "the drive was at its current limit in this period";
param rw float scale = 1.0 "internal unit (mm or rad) per joint unit";
param rw float kv = 100.0 "position-loop gain, 1/s";
param rw float kff = 0.0 "velocity feed-forward fraction";
param rw float kp = 1.0 "velocity-loop gain, force per internal unit/s";
param rw float ti = 0.01 "velocity-loop integral time, s";
param rw float minv = 1.0 "acceleration per force (unit scale / inertia)";
param rw float visc = 0.0 "viscous friction, force per internal unit/s";
param rw float umax = 1e9 "force limit";
param rw float res = 0.0 "encoder resolution, internal units (0: ideal)";
param rw float fc = 0.0 "LuGre Coulomb level";
param rw float fs = 0.0 "LuGre Stribeck excess";
param rw float vs = 1.0 "LuGre Stribeck velocity";
param rw float s0 = 0.0 "LuGre bristle stiffness (0: no LuGre friction)";
param rw float s1 = 0.0 "LuGre bristle damping";
param rw float a3 = 0.0 "asymmetric friction of negative motion";
param rw float d_amp_#[4] = 0.0 "repeating disturbance amplitude";
param rw float d_len_#[4] = 1.0 "its wavelength, internal units";
param rw float d_phase_#[4] = 0.0 "its phase, rad";
param rw s32 nsub = 1 "sub-steps per servo period";
variable double x;
variable double v;
variable double z;
variable double integ;
variable double r_prev;
variable int started;
function _;
license "GPL";
;;
#include <rtapi_math.h>

/* the load encoder: p quantised to step q (0: ideal); no argument may share a pin's name */
static double quantise(double p, double q) {
    return q > 0.0 ? floor(p / q + 0.5) * q : p;
}

FUNCTION(_) {
    double T = fperiod;
    double r = pos_cmd * scale;
    int n = nsub > 0 ? nsub : 1;
    double h = T / n;
    double vcmd, ev, u, f, g, av, z0, zss, acc;
    int k, j, sat = 0;
    if (!started) {
        x = r; v = 0.0; z = 0.0; integ = 0.0; r_prev = r; started = 1;
    }
    vcmd = kv * (r - quantise(x, res)) + kff * (r - r_prev) / T;
    r_prev = r;
    for (k = 0; k < n; k++) {
        ev = vcmd - v;
        u = kp * (ev + integ / ti);
        if (u > umax) { u = umax; sat = 1; }
        else if (u < -umax) { u = -umax; sat = 1; }
        else integ += ev * h;
        f = 0.0;
        if (s0 > 0.0) {
            g = fc + fs * exp(-(v / vs) * (v / vs));
            av = fabs(v);
            z0 = z;
            if (av > 0.0 && g > 0.0) {
                zss = g * v / (s0 * av);
                z = zss + (z - zss) * exp(-s0 * av * h / g);
            }
            f = s0 * z + s1 * (z - z0) / h;
            if (v < 0.0 && a3 != 0.0) f -= fmin(-v / 0.05, 1.0) * a3;
        }
        for (j = 0; j < 4; j++)
            if (d_amp(j) != 0.0) f += d_amp(j) * sin(2.0 * M_PI * x / d_len(j) + d_phase(j));
        acc = minv * (u - f - visc * v);
        v += acc * h;
        x += v * h;
    }
    pos_fb = quantise(x, res) / scale;
    vel = v / scale;
    saturated = sat;
}
