// akhcfs_sumo.sim._fast_step: one batch step of sim/batch.py (speeds set, simulationStep, read-back) in one call.
//
// The pure-Python path of sim/batch.py makes, per step, one SWIG call per set speed, one simulationStep and one
// SWIG call per value read back. This extension makes exactly the same libsumo C++ calls in the same order
// (Vehicle::setSpeed for every scripted vehicle, Simulation::step(0), Vehicle::getLanePosition then
// Vehicle::getSpeed for the vehicles read, Vehicle::getFuelConsumption then Vehicle::getCO2Emission for every
// vehicle when energy is recorded, Simulation::getCollidingVehiclesNumber), so a run gives the same bits; it
// only removes the Python-to-C++ crossing per value. It is linked against the libsumo Python module's own
// _libsumo.so (the simulation the Python side started), never against the eclipse-sumo wheel's libsumocpp.so
// (a second, separate libsumo). Every C++ exception is caught here and raised as the error class handed to the
// Stepper (the project's SumoError).

#include <cstdint>
#include <exception>
#include <stdexcept>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <libsumo/Lane.h>
#include <libsumo/Simulation.h>
#include <libsumo/Vehicle.h>

namespace nb = nanobind;

#ifndef AKHCFS_LIBSUMO_VERSION
#define AKHCFS_LIBSUMO_VERSION "unknown"
#endif
#ifndef AKHCFS_HEADERS_VERSION
#define AKHCFS_HEADERS_VERSION "unknown"
#endif

using Out1 = nb::ndarray<double, nb::numpy, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using In2 = nb::ndarray<const double, nb::numpy, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Index1 = nb::ndarray<const std::int64_t, nb::numpy, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

namespace {

// Runs f; a C++ exception becomes the Python exception `error` with "<what>: <message>".
template <typename F>
auto guarded(nb::handle error, const char* what, F&& f) -> decltype(f()) {
    std::string message;
    try {
        return f();
    } catch (const std::exception& e) {
        message = std::string(what) + ": " + e.what();
    } catch (...) {
        message = std::string(what) + ": an unknown C++ exception";
    }
    PyErr_SetString(error.ptr(), message.c_str());
    throw nb::python_error();
}

class Stepper {
public:
    explicit Stepper(nb::object error) : error_(std::move(error)) {}

    // The buffers of a batch: the next speeds (B, NV) and the read-back outputs (capacity: vehicles at once).
    void bind(In2 v_next, Out1 x, Out1 v, Out1 fuel, Out1 co2) {
        guarded(error_, "C++ fast step: bind", [&]() {
            if (x.shape(0) != v.shape(0) || fuel.shape(0) != x.shape(0) || co2.shape(0) != x.shape(0)) {
                throw std::invalid_argument("the read-back buffers must have one length");
            }
            v_next_ = std::move(v_next);
            x_ = std::move(x);
            v_ = std::move(v);
            fuel_ = std::move(fuel);
            co2_ = std::move(co2);
            bound_ = true;
            set_ids_.clear();
            read_ids_.clear();
            human_ids_.clear();
            set_at_.clear();
        });
    }

    // The flat order of the step's calls: scripted vehicles (ids, flat index b * NV + i into v_next), every
    // vehicle and the humans alone, in the order finish_step reads them; v_max is the highest speed SUMO takes
    // as set.
    void layout(std::vector<std::string> set_ids, Index1 set_at, std::vector<std::string> read_ids,
                std::vector<std::string> human_ids, double v_max) {
        guarded(error_, "C++ fast step: layout", [&]() {
            if (!bound_) {
                throw std::logic_error("bind() the batch's buffers before layout()");
            }
            if (set_at.shape(0) != set_ids.size()) {
                throw std::invalid_argument("one flat index per set speed");
            }
            if (read_ids.size() > x_.shape(0) || human_ids.size() > read_ids.size()) {
                throw std::invalid_argument("more vehicles than the bound buffers hold");
            }
            const std::int64_t n_flat = static_cast<std::int64_t>(v_next_.size());
            std::vector<std::int64_t> at(set_at.data(), set_at.data() + set_at.shape(0));
            for (std::int64_t k : at) {
                if (k < 0 || k >= n_flat) {
                    throw std::invalid_argument("a flat index outside the next-speed array");
                }
            }
            set_at_ = std::move(at);
            set_ids_ = std::move(set_ids);
            read_ids_ = std::move(read_ids);
            human_ids_ = std::move(human_ids);
            v_max_ = v_max;
        });
    }

    // One step: the set speeds, Simulation::step, the read-back. Returns (humans_only, values read per
    // quantity, colliding vehicles). With humans_only (every set speed in [0, v_max]) only the humans'
    // positions and speeds are read, else every vehicle's; fuel and CO2 of every vehicle when `energy`.
    std::tuple<bool, std::size_t, int> step(bool energy) {
        return guarded(error_, "SUMO failed in a batch step (C++ fast step)", [&]() {
            if (!bound_) {
                throw std::logic_error("bind() and layout() before step()");
            }
            const double* vn = v_next_.data();
            bool humans_only = true;
            for (std::size_t j = 0; j < set_ids_.size(); ++j) {
                const double s = vn[set_at_[j]];
                humans_only = humans_only && (s >= 0.0 && s <= v_max_);
                libsumo::Vehicle::setSpeed(set_ids_[j], s);
            }
            libsumo::Simulation::step(0.);
            const std::vector<std::string>& ids = humans_only ? human_ids_ : read_ids_;
            double* x = x_.data();
            double* v = v_.data();
            for (std::size_t j = 0; j < ids.size(); ++j) {
                x[j] = libsumo::Vehicle::getLanePosition(ids[j]);
            }
            for (std::size_t j = 0; j < ids.size(); ++j) {
                v[j] = libsumo::Vehicle::getSpeed(ids[j]);
            }
            if (energy) {
                double* f = fuel_.data();
                double* c = co2_.data();
                for (std::size_t j = 0; j < read_ids_.size(); ++j) {
                    f[j] = libsumo::Vehicle::getFuelConsumption(read_ids_[j]);
                }
                for (std::size_t j = 0; j < read_ids_.size(); ++j) {
                    c[j] = libsumo::Vehicle::getCO2Emission(read_ids_[j]);
                }
            }
            const int n_col = libsumo::Simulation::getCollidingVehiclesNumber();
            return std::make_tuple(humans_only, ids.size(), n_col);
        });
    }

    // Positions, speeds, fuel and CO2 of `ids` (the check that this extension reads the Python side's
    // simulation: the same values as the SWIG getters).
    std::vector<std::vector<double>> read(const std::vector<std::string>& ids) {
        return guarded(error_, "SUMO refused a read (C++ fast step)", [&]() {
            std::vector<std::vector<double>> out(4);
            for (const std::string& id : ids) {
                out[0].push_back(libsumo::Vehicle::getLanePosition(id));
                out[1].push_back(libsumo::Vehicle::getSpeed(id));
                out[2].push_back(libsumo::Vehicle::getFuelConsumption(id));
                out[3].push_back(libsumo::Vehicle::getCO2Emission(id));
            }
            return out;
        });
    }

    // What the simulation this extension is linked to reports: loaded, version, time, lane lengths.
    nb::tuple probe(const std::vector<std::string>& lanes) {
        auto r = guarded(error_, "SUMO refused a probe (C++ fast step)", [&]() {
            const bool loaded = libsumo::Simulation::isLoaded();
            std::pair<int, std::string> version = libsumo::Simulation::getVersion();
            double time = loaded ? libsumo::Simulation::getTime() : -1.0;
            std::vector<double> lengths;
            if (loaded) {
                for (const std::string& lane : lanes) {
                    lengths.push_back(libsumo::Lane::getLength(lane));
                }
            }
            return std::make_tuple(loaded, version, time, lengths);
        });
        return nb::make_tuple(std::get<0>(r), std::get<1>(r), std::get<2>(r), std::get<3>(r));
    }

private:
    nb::object error_;
    In2 v_next_;
    Out1 x_, v_, fuel_, co2_;
    std::vector<std::string> set_ids_, read_ids_, human_ids_;
    std::vector<std::int64_t> set_at_;
    double v_max_ = 0.0;
    bool bound_ = false;
};

}  // namespace

NB_MODULE(_fast_step, m) {
    m.doc() = "One batch step of akhcfs_sumo.sim.batch through libsumo's C++ API (see csrc/fast_step.cpp).";
    m.attr("LIBSUMO_VERSION") = AKHCFS_LIBSUMO_VERSION;
    m.attr("HEADERS_VERSION") = AKHCFS_HEADERS_VERSION;
    m.attr("ABI_VERSION") = 1;
    nb::set_leak_warnings(false);  // a Stepper still referenced at interpreter exit is not a leak worth a line
    nb::class_<Stepper>(m, "Stepper")
        .def(nb::init<nb::object>(), nb::arg("error"))
        .def("bind", &Stepper::bind, nb::arg("v_next"), nb::arg("x"), nb::arg("v"), nb::arg("fuel"), nb::arg("co2"))
        .def("layout", &Stepper::layout, nb::arg("set_ids"), nb::arg("set_at"), nb::arg("read_ids"),
             nb::arg("human_ids"), nb::arg("v_max"))
        .def("step", &Stepper::step, nb::arg("energy"))
        .def("read", &Stepper::read, nb::arg("ids"))
        .def("probe", &Stepper::probe, nb::arg("lanes"));
}
