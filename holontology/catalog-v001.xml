<?xml version="1.0" encoding="UTF-8" standalone="no"?>
<!-- OASIS XML catalog: lets Protégé (and any OWL tool that reads catalogs) resolve the
     Holontology imports to the files beside this catalog, offline. -->
<catalog prefer="public" xmlns="urn:oasis:names:tc:entity:xmlns:xml:catalog">
    <group id="lmas-kg holontology" prefer="public" xml:base="">
        <uri id="flermo" name="https://w3id.org/lmas-kg/flermo" uri="flermo.ttl"/>
        <uri id="flermo-1.0.0" name="https://w3id.org/lmas-kg/1.0.0/flermo" uri="flermo.ttl"/>
        <uri id="hollonto" name="https://w3id.org/lmas-kg/hollonto" uri="hollonto.ttl"/>
        <uri id="hollonto-1.0.0" name="https://w3id.org/lmas-kg/1.0.0/hollonto" uri="hollonto.ttl"/>
        <uri id="holontology" name="https://w3id.org/lmas-kg/holontology" uri="holontology.ttl"/>
        <uri id="holontology-1.0.0" name="https://w3id.org/lmas-kg/1.0.0/holontology" uri="holontology.ttl"/>
    </group>
</catalog>
